/* SPDX-License-Identifier: GPL-3.0-or-later */
/* The DVR part of a segment for the variant's classification: pre-integrated table lookups
 * (with the stack over length), post-classified samples, pre-classified voxels.
 * With EMISSION_FIELD the pre-integrated path adds a second, purely emitting field (its own
 * scalar texture and table stack), combined per segment (segment_math.combine_segments).
 * Requires: rays.glsl, segment_math.glsl; CLASSIFICATION, MODE, SPLIT_SEGMENTS,
 * EMISSION_FIELD and the enum ordinals (variants.py). */

#if CLASSIFICATION == PRE_INTEGRATED && MODE != MODE_ISOSURFACES
/* Table lookup at texel centres: x = back scalar, y = front scalar, layer = length index. */
vec4 table_fetch(float sf, float sb, float layer)
{
  float n = params.table_size;
  vec2 uv = (vec2(sb, sf) * (n - 1.0) + 0.5) / n;
  return texture(preintegration_table, vec3(uv, layer));
}

#  if EMISSION_FIELD
/* The emission field (a pure emitter with its own transfer function and table stack). */
float emission_scalar_at(vec3 point)
{
  return texture(emission_volume, volume_axes(texture_coordinate(point))).r;
}

vec4 emission_fetch(float ef, float eb, float layer)
{
  float n = params.emission_table_size;
  vec2 uv = (vec2(eb, ef) * (n - 1.0) + 0.5) / n;
  return texture(emission_table, vec3(uv, layer));
}
#  endif

#  if SPLIT_SEGMENTS
/* The nearest layer of a stack (first length, spacing, layers) to `length`, and the ratio
 * the partial-segment rule rescales it by. */
vec2 nearest_layer(float length, float first, float spacing, float layers)
{
  float layer = clamp(floor((length - first) / spacing + 0.5), 0.0, layers - 1.0);
  return vec2(layer, length / (first + layer * spacing));
}

/* Pre-integrated segment of any length, one fetch: the nearest table layer, rescaled to the
 * exact length by the partial-segment rule. The split ray caster looks up half segments in
 * a stack of half lengths, so inside the stack the length is within half a layer step
 * (render_plan.LAYER_STEP / 2 = 12.5 %) of a layer; the blend of two layers below would
 * double the table work for no visible gain (measured in docs/design.md §5), and a SIMD
 * GPU or llvmpipe pays for both sides of its branch. */
vec4 preintegrated_segment(float sf, float sb, float length)
{
  vec2 layer = nearest_layer(length, params.table_first_length, params.table_layer_spacing,
                             params.table_layers);
  return rescale_segment(table_fetch(sf, sb, layer.x), layer.y);
}

#    if EMISSION_FIELD
vec4 emission_segment(float ef, float eb, float length)
{
  vec2 layer = nearest_layer(length, params.emission_table_first_length,
                             params.emission_table_layer_spacing, params.emission_table_layers);
  return rescale_segment(emission_fetch(ef, eb, layer.x), layer.y);
}
#    endif
#  else
/* The two layers of a stack around `length`: (lower, upper, blend, unused). */
vec4 layer_pair(float length, float first, float spacing, float layers)
{
  float position = clamp((length - first) / spacing, 0.0, layers - 1.0);
  float lower = floor(position);
  return vec4(lower, min(lower + 1.0, layers - 1.0), position - lower, 0.0);
}

/* Pre-integrated segment of any length: the two table layers around `length`, each
 * rescaled to the exact length by the partial-segment rule, blended linearly. */
vec4 preintegrated_segment(float sf, float sb, float length)
{
  float first = params.table_first_length;
  float spacing = params.table_layer_spacing;
  vec4 pair = layer_pair(length, first, spacing, params.table_layers);
  vec4 a = rescale_segment(table_fetch(sf, sb, pair.x), length / (first + pair.x * spacing));
  if (pair.z <= 0.0) {
    return a;
  }
  vec4 b = rescale_segment(table_fetch(sf, sb, pair.y), length / (first + pair.y * spacing));
  return mix(a, b, pair.z);
}

#    if EMISSION_FIELD
vec4 emission_segment(float ef, float eb, float length)
{
  float first = params.emission_table_first_length;
  float spacing = params.emission_table_layer_spacing;
  vec4 pair = layer_pair(length, first, spacing, params.emission_table_layers);
  vec4 a = rescale_segment(emission_fetch(ef, eb, pair.x), length / (first + pair.x * spacing));
  if (pair.z <= 0.0) {
    return a;
  }
  vec4 b = rescale_segment(emission_fetch(ef, eb, pair.y), length / (first + pair.y * spacing));
  return mix(a, b, pair.z);
}
#    endif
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

/* The emission field added to a segment of the main field, by the rule of
 * core/media.combine_segments; its scalar is fetched at the segment's two ends (the split ray
 * caster calls this per half). Applied after shading: fire glows, it is not lit. */
vec4 with_emission(vec4 segment, vec3 pf, vec3 pb, float length)
{
#if CLASSIFICATION == PRE_INTEGRATED && MODE != MODE_ISOSURFACES && EMISSION_FIELD
  return combine_segments(
      segment, emission_segment(emission_scalar_at(pf), emission_scalar_at(pb), length));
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
