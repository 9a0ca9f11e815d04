/* SPDX-License-Identifier: GPL-3.0-or-later */
/* The ray caster's segment integration (RAYCAST, gpu_shaders/features/frame.py): the
 * pieces of the march (march_state.glsl) integrated by segment.glsl.
 *
 * A piece is a stretch along which the scalar is taken linear (what pre-integration
 * assumes): a whole segment, or with SPLIT_SEGMENTS each half of one. Pre-integration
 * assumes the trilinear scalar linear from the front to the back sample, but along a ray it
 * is cubic between the voxel-centre planes (and kinked where the ray crosses a cell face):
 * sampling the midpoint as well and integrating the halves as pieces of their own costs one
 * more voxel fetch for three to four times less error (docs/design.md §5). Always, not only
 * where the midpoint departs from linear: a SIMD GPU (and llvmpipe) pays for a branch that
 * any pixel of a group takes, and most groups have one.
 *
 * Part of a piece, [t_front, t), is integrated with the scalar interpolated linearly at t:
 * exactly the piece's own linear model, so cutting a piece changes nothing but the table
 * lookups' lengths.
 * Requires: march_state.glsl, segment.glsl.
 * Reads: SPLIT_SEGMENTS. */

/* The part of the current piece from its front to `t`, premultiplied; the march moves to
 * `t`, or to the next piece when `t` is at or past the piece's end. One integrate_segment
 * either way (the end point is selected, not branched on), so the code that a SIMD
 * rasteriser runs per piece is not doubled. */
vec4 piece_part(float t)
{
  bool whole = t >= march.t_back;
  float t_to = whole ? march.t_back : t;
  vec3 p = whole ? march.p_back : object_point(march_ray, t);
  float s = whole ? march.s_back
                  : mix(march.s_front, march.s_back,
                        (t - march.t_front) / max(march.t_back - march.t_front, 1e-30));
  SampleGradient g = whole ? march.g_back : SampleGradient(vec3(0.0), false);
  vec4 part = integrate_segment(march_ray, march.p_front, p, march.s_front, s,
                                t_to - march.t_front, march.g_front, g);
  if (whole) {
    march.g_back = g;
    next_piece_deferred();
  }
  else {
    march.t_front = t;
    march.p_front = p;
    march.s_front = s;
    march.g_front = g;
  }
  return part;
}

/* The rest of the current segment from its front, premultiplied (both halves with
 * SPLIT_SEGMENTS; from the second half, that half and an empty one); the march moves to the
 * next segment. One volume alone needs no cuts, and
 * this straight-line form is a third cheaper under llvmpipe than march_part's branches
 * (measured on 64³ at 512²: the same frame time as a loop with no state machine). */
vec4 march_segment()
{
#if SPLIT_SEGMENTS
  vec4 front = integrate_segment(march_ray, march.p_front, march.p_back, march.s_front,
                                 march.s_back, march.t_back - march.t_front, march.g_front,
                                 march.g_back);
  SampleGradient g_end = SampleGradient(vec3(0.0), false);
  vec4 back = integrate_segment(march_ray, march.p_back, march.p_segment_end, march.s_back,
                                march.s_segment_end, march.t_segment_end - march.t_back,
                                march.g_back, g_end);
  march.first_half = false;
  march.t_back = march.t_segment_end;
  march.p_back = march.p_segment_end;
  march.s_back = march.s_segment_end;
  march.g_back = g_end;
  next_piece();
  return front + (1.0 - front.a) * back;
#else
  vec4 piece = piece_part(march.t_back);
  march_refill();
  return piece;
#endif
}

/* The part of the current segment from its front to `t` (<= march_back()), premultiplied,
 * both halves where it crosses the midpoint; the march moves to `t`, or to the next segment
 * at its end. */
vec4 march_part(float t)
{
#if SPLIT_SEGMENTS
  bool crosses = march.first_half && t > march.t_back;
#endif
  vec4 part = piece_part(t);
#if SPLIT_SEGMENTS
  if (crosses) {
    part += (1.0 - part.a) * piece_part(t);
  }
#endif
  return part;
}
