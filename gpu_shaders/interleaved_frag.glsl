/* SPDX-License-Identifier: GPL-3.0-or-later */
/* The interleaved ray caster: up to four overlapping volumes in one pass, integrated in one
 * depth order. Each volume is its own march (raycast_march.glsl, compiled once per volume
 * with the suffix _s0 .. _s3, its own uniform block, textures and variant). The ray is cut
 * wherever any volume's piece begins or ends; on each cut piece every volume inside it
 * integrates its part (its scalar linear along its own piece, so the cut changes nothing
 * but table-lookup lengths), and the parts are combined as media sharing the segment
 * (segment_math.combine_segments: optical depths add, exact for homogeneous media), then
 * composited front to back. SLOTS: how many volumes. */

#define MARCH_DONE 1e29 /* march_front's INFINITE_DISTANCE (rays.glsl) is 1e30 */

/* Each slot is written out (no dispatch on a slot index: a switch in a loop makes a SIMD
 * rasteriser run every slot's integration under a mask, measured 9x the sum of the volumes
 * alone under llvmpipe). */

vec4 segment;
bool segment_empty;

void add_part(vec4 part)
{
  /* a branch, not a select: the media rule (two logarithms, an exponential) only where two
   * volumes share the piece */
  if (segment_empty) {
    segment = part;
  }
  else {
    segment = combine_segments(segment, part);
  }
  segment_empty = false;
}

void main()
{
  /* every march begins (no short-circuit: each sets up its own state) */
  bool hit = march_begin_s0();
#if SLOTS > 1
  hit = march_begin_s1() || hit;
#endif
#if SLOTS > 2
  hit = march_begin_s2() || hit;
#endif
#if SLOTS > 3
  hit = march_begin_s3() || hit;
#endif
  if (!hit) {
    discard;
  }
  vec4 result = vec4(0.0);
  for (;;) {
    /* the earliest point not yet integrated, and the next cut after it: the nearest end of
     * a piece that holds it, or the nearest entry of a volume not yet entered */
    float f0 = march_front_s0();
    float t = f0;
#if SLOTS > 1
    float f1 = march_front_s1();
    t = min(t, f1);
#endif
#if SLOTS > 2
    float f2 = march_front_s2();
    t = min(t, f2);
#endif
#if SLOTS > 3
    float f3 = march_front_s3();
    t = min(t, f3);
#endif
    if (t >= MARCH_DONE) {
      break;
    }
    float cut = (f0 > t) ? f0 : march_back_s0();
#if SLOTS > 1
    cut = min(cut, (f1 > t) ? f1 : march_back_s1());
#endif
#if SLOTS > 2
    cut = min(cut, (f2 > t) ? f2 : march_back_s2());
#endif
#if SLOTS > 3
    cut = min(cut, (f3 > t) ? f3 : march_back_s3());
#endif
    segment_empty = true;
    if (f0 <= t) {
      add_part(march_part_s0(cut));
    }
#if SLOTS > 1
    if (f1 <= t) {
      add_part(march_part_s1(cut));
    }
#endif
#if SLOTS > 2
    if (f2 <= t) {
      add_part(march_part_s2(cut));
    }
#endif
#if SLOTS > 3
    if (f3 <= t) {
      add_part(march_part_s3(cut));
    }
#endif
    result += (1.0 - result.a) * segment;
    if (result.a >= params_s0.early_termination_alpha) {
      break;
    }
  }
  out_colour = result;
}
