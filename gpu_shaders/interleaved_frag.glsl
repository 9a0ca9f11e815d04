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

float front_of(int slot)
{
  switch (slot) {
#if SLOTS > 1
    case 1:
      return march_front_s1();
#endif
#if SLOTS > 2
    case 2:
      return march_front_s2();
#endif
#if SLOTS > 3
    case 3:
      return march_front_s3();
#endif
    default:
      return march_front_s0();
  }
}

float back_of(int slot)
{
  switch (slot) {
#if SLOTS > 1
    case 1:
      return march_back_s1();
#endif
#if SLOTS > 2
    case 2:
      return march_back_s2();
#endif
#if SLOTS > 3
    case 3:
      return march_back_s3();
#endif
    default:
      return march_back_s0();
  }
}

vec4 part_of(int slot, float t)
{
  switch (slot) {
#if SLOTS > 1
    case 1:
      return march_part_s1(t);
#endif
#if SLOTS > 2
    case 2:
      return march_part_s2(t);
#endif
#if SLOTS > 3
    case 3:
      return march_part_s3(t);
#endif
    default:
      return march_part_s0(t);
  }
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
    /* the earliest point not yet integrated, and the next cut after it */
    float t = MARCH_DONE;
    for (int slot = 0; slot < SLOTS; slot++) {
      t = min(t, front_of(slot));
    }
    if (t >= MARCH_DONE) {
      break;
    }
    float cut = MARCH_DONE;
    for (int slot = 0; slot < SLOTS; slot++) {
      float front = front_of(slot);
      cut = min(cut, (front > t) ? front : back_of(slot));
    }
    vec4 segment = vec4(0.0);
    bool first = true;
    for (int slot = 0; slot < SLOTS; slot++) {
      if (front_of(slot) <= t) {
        vec4 part = part_of(slot, cut);
        segment = first ? part : combine_segments(segment, part);
        first = false;
      }
    }
    result += (1.0 - result.a) * segment;
    if (result.a >= params_s0.early_termination_alpha) {
      break;
    }
  }
  out_colour = result;
}
