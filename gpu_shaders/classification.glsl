/* SPDX-License-Identifier: GPL-3.0-or-later */
/* The DVR part of a segment for the variant's classification: pre-integrated table lookups
 * (table_stack.glsl), post-classified samples, pre-classified voxels; and the emission
 * field added to it (emission.glsl), combined per segment (segment_math.combine_segments).
 * Requires: rays.glsl, segment_math.glsl,
 * table_stack.glsl when CLASSIFICATION == PRE_INTEGRATED && MODE != MODE_ISOSURFACES,
 * emission.glsl when EMISSION_FIELD.
 * Reads: CLASSIFICATION, MODE, EMISSION_FIELD. */

#if CLASSIFICATION == POST_CLASSIFIED && MODE != MODE_ISOSURFACES
/* (emission.rgb, tau) of the transfer function at scalar s (post-classification). */
vec4 classify(float s)
{
  float n = float(textureSize(transfer_function, 0).x);
  return texture(transfer_function, vec2((s * (n - 1.0) + 0.5) / n, 0.5));
}
#endif

/* The emission field added to a segment of the main field, by the rule of
 * core/media.combine_segments. Applied after shading: fire glows, it is not lit. */
vec4 with_emission(vec4 segment, vec3 pf, vec3 pb, float length)
{
#if EMISSION_FIELD
  return combine_segments(segment, emission_segment(pf, pb, length));
#else
  return segment;
#endif
}

/* The main field's DVR part of a segment from pf to pb (object space) with scalars sf, sb
 * there and `length` in world units (what shading lights). All classifications fetch the
 * same two points; only where the TF is applied differs. */
vec4 main_segment(vec3 pf, vec3 pb, float sf, float sb, float length)
{
#if MODE == MODE_ISOSURFACES
  return vec4(0.0);
#elif CLASSIFICATION == PRE_INTEGRATED
  return stack_segment(preintegration_table, params.main_stack, sf, sb, length);
#else
#  if CLASSIFICATION == POST_CLASSIFIED
  vec4 front = classify(sf);
  vec4 back = classify(sb);
#  else /* PRE_CLASSIFIED: the TF was applied per voxel, the texture interpolates the result */
  vec4 front = texture(classified_volume, volume_axes(texture_coordinate(pf)));
  vec4 back = texture(classified_volume, volume_axes(texture_coordinate(pb)));
#  endif
  vec4 mean = 0.5 * (front + back);
  return homogeneous_segment(mean.rgb, mean.a, length);
#endif
}
