/* SPDX-License-Identifier: GPL-3.0-or-later */
/* Pre-integrated ray caster of one volume: its march (march_state.glsl) a segment at a
 * time (march_integration.glsl), composited front to back, with early termination.
 * Requires: march_integration.glsl. */
void main()
{
  if (!march_begin()) {
    discard;
  }
  vec4 result = vec4(0.0);
  while (march_front() < INFINITE_DISTANCE) {
    result += (1.0 - result.a) * march_segment();
    if (result.a >= params.early_termination_alpha) {
      break;
    }
  }
  out_colour = result;
}
