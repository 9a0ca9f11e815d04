/* SPDX-License-Identifier: GPL-3.0-or-later */
/* The DVR part of a segment for the variant's classification: pre-integrated table lookups
 * (with the stack over length), post-classified samples, pre-classified voxels.
 * Requires: rays.glsl, segment_math.glsl; CLASSIFICATION, MODE, SPLIT_SEGMENTS and the
 * enum ordinals (variants.py). */

#if CLASSIFICATION == PRE_INTEGRATED && MODE != MODE_ISOSURFACES
/* Table lookup at texel centres: x = back scalar, y = front scalar, layer = length index. */
vec4 table_fetch(float sf, float sb, float layer)
{
  float n = params.table_size;
  vec2 uv = (vec2(sb, sf) * (n - 1.0) + 0.5) / n;
  return texture(preintegration_table, vec3(uv, layer));
}

#  if SPLIT_SEGMENTS
/* Pre-integrated segment of any length, one fetch: the nearest table layer, rescaled to the
 * exact length by the partial-segment rule. The split ray caster looks up half segments in
 * a stack of half lengths, so inside the stack the length is within half a layer step
 * (render_plan.LAYER_STEP / 2 = 12.5 %) of a layer; the blend of two layers below would
 * double the table work for no visible gain (measured in docs/design.md §5), and a SIMD
 * GPU or llvmpipe pays for both sides of its branch. */
vec4 preintegrated_segment(float sf, float sb, float length)
{
  float layer = clamp(floor((length - params.table_first_length) / params.table_layer_spacing + 0.5),
                      0.0, params.table_layers - 1.0);
  float layer_length = params.table_first_length + layer * params.table_layer_spacing;
  return rescale_segment(table_fetch(sf, sb, layer), length / layer_length);
}
#  else
/* Pre-integrated segment of any length: the two table layers around `length`, each
 * rescaled to the exact length by the partial-segment rule, blended linearly. */
vec4 preintegrated_segment(float sf, float sb, float length)
{
  float layers = params.table_layers;
  float position = clamp((length - params.table_first_length) / params.table_layer_spacing, 0.0,
                         layers - 1.0);
  float lower = floor(position);
  float upper = min(lower + 1.0, layers - 1.0);
  float blend = position - lower;
  float lower_length = params.table_first_length + lower * params.table_layer_spacing;
  float upper_length = params.table_first_length + upper * params.table_layer_spacing;
  vec4 a = rescale_segment(table_fetch(sf, sb, lower), length / lower_length);
  if (blend <= 0.0) {
    return a;
  }
  vec4 b = rescale_segment(table_fetch(sf, sb, upper), length / upper_length);
  return mix(a, b, blend);
}
#  endif
#endif

#if CLASSIFICATION == POST_CLASSIFIED && MODE != MODE_ISOSURFACES
/* (emission.rgb, tau) of the transfer function at scalar s (post-classification). */
vec4 classify(float s)
{
  float n = float(textureSize(transfer_function, 0).x);
  return texture(transfer_function, vec2((s * (n - 1.0) + 0.5) / n, 0.5));
}
#endif

/* The DVR part of a segment from pf to pb (object space) with scalars sf, sb there and
 * `length` in world units. All classifications fetch the same two points; only where the TF
 * is applied differs. */
vec4 dvr_segment(vec3 pf, vec3 pb, float sf, float sb, float length)
{
#if MODE == MODE_ISOSURFACES
  return vec4(0.0);
#elif CLASSIFICATION == PRE_INTEGRATED
  return preintegrated_segment(sf, sb, length);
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
