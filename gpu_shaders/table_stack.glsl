/* SPDX-License-Identifier: GPL-3.0-or-later */
/* A pre-integrated segment looked up in a table stack over length (struct TableStack,
 * generated from gpu_shaders/features/classification.TABLE_STACK): the main table and the
 * emission field's are both one, so this is the one lookup rule for both. Texel centres:
 * x = back scalar, y = front scalar, layer = length index.
 * Requires: segment_math.glsl.
 * Reads: SPLIT_SEGMENTS. */

vec2 stack_uv(TableStack stack, float sf, float sb)
{
  float n = stack.size;
  return (vec2(sb, sf) * (n - 1.0) + 0.5) / n;
}

#if SPLIT_SEGMENTS
/* Pre-integrated segment of any length, one fetch: the nearest table layer, rescaled to the
 * exact length by the partial-segment rule. The split ray caster looks up half segments in
 * a stack of half lengths, so inside the stack the length is within half a layer step
 * (render_plan.LAYER_STEP / 2 = 12.5 %) of a layer; the blend of two layers below would
 * double the table work for no visible gain (measured in docs/design.md §5), and a SIMD
 * GPU or llvmpipe pays for both sides of its branch. */
vec4 stack_segment(sampler2DArray table, TableStack stack, float sf, float sb, float length)
{
  float layer = clamp(floor((length - stack.first_length) / stack.layer_spacing + 0.5), 0.0,
                      stack.layers - 1.0);
  float ratio = length / (stack.first_length + layer * stack.layer_spacing);
  return rescale_segment(texture(table, vec3(stack_uv(stack, sf, sb), layer)), ratio);
}
#else
/* Pre-integrated segment of any length: the two table layers around `length`, each
 * rescaled to the exact length by the partial-segment rule, blended linearly. */
vec4 stack_segment(sampler2DArray table, TableStack stack, float sf, float sb, float length)
{
  float first = stack.first_length;
  float spacing = stack.layer_spacing;
  float position = clamp((length - first) / spacing, 0.0, stack.layers - 1.0);
  float lower = floor(position);
  float upper = min(lower + 1.0, stack.layers - 1.0);
  float blend = position - lower;
  vec2 uv = stack_uv(stack, sf, sb);
  vec4 a = rescale_segment(texture(table, vec3(uv, lower)), length / (first + lower * spacing));
  if (blend <= 0.0) {
    return a;
  }
  vec4 b = rescale_segment(texture(table, vec3(uv, upper)), length / (first + upper * spacing));
  return mix(a, b, blend);
}
#endif
