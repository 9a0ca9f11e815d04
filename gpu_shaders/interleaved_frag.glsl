/* SPDX-License-Identifier: GPL-3.0-or-later */
/* The interleaved ray caster: up to four overlapping volumes in one pass, integrated in one
 * depth order. Each volume is its own march (raycast_march.glsl, compiled once per volume
 * with the suffix _s0 .. _s3, its own uniform block, textures and variant). Where a
 * volume's next segment ends before any other volume begins, it runs alone (solo_runs).
 * Where segments overlap, the ray is cut wherever any volume's segment begins or ends; on
 * each cut every volume inside integrates its part (its scalar linear along its own
 * segment, so the cut changes nothing but table-lookup lengths), and the parts are combined
 * as media sharing the stretch (segment_math.combine_segments: optical depths add, exact
 * for homogeneous media), then composited front to back. SLOTS: how many volumes. */

#define MARCH_DONE 1e29 /* march_front's INFINITE_DISTANCE (rays.glsl) is 1e30 */

/* ORDERED (the scene's Overlapping Volumes: Fast): no cuts; the volume whose next segment
 * has the nearest midpoint is integrated, its whole segment composited over the others'
 * (exact opacity, a colour error second order in the segments' opacities, docs/design.md
 * §5), at about the sum of the volumes' costs. Otherwise a volume runs alone only while its
 * next segment ends before any other volume begins, and overlaps are cut (shared_cut). */
#if ORDERED
#  define OWN_KEY_s0 march_mid_s0()
#  define OTHER_KEY_s0 march_mid_s0()
#  define OWN_KEY_s1 march_mid_s1()
#  define OTHER_KEY_s1 march_mid_s1()
#  define OWN_KEY_s2 march_mid_s2()
#  define OTHER_KEY_s2 march_mid_s2()
#  define OWN_KEY_s3 march_mid_s3()
#  define OTHER_KEY_s3 march_mid_s3()
#else
#  define OWN_KEY_s0 march_back_s0()
#  define OTHER_KEY_s0 march_front_s0()
#  define OWN_KEY_s1 march_back_s1()
#  define OTHER_KEY_s1 march_front_s1()
#  define OWN_KEY_s2 march_back_s2()
#  define OTHER_KEY_s2 march_front_s2()
#  define OWN_KEY_s3 march_back_s3()
#  define OTHER_KEY_s3 march_front_s3()
#endif

/* Each slot is written out: no dispatch on a slot index (a switch in a loop made llvmpipe
 * run every slot's integration under a mask, 9x the sum of the volumes alone). Where volumes
 * do not overlap along the ray, each runs alone (solo_runs); only where their segments
 * overlap are they cut and combined. */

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

vec4 result;

/* Every volume whose next segment ends before any other volume's front runs alone, whole
 * segments at a time (march_segment, also right from a cut segment's rest), in a loop of
 * its own: a SIMD rasteriser (llvmpipe) skips a loop no lane enters but runs the body of an
 * `if` whenever any lane takes it, so a loop is the only branch that saves work there
 * (measured: a guarded first step before each loop cost 1.6x -> 1.43x when removed). */
void solo_runs()
{
  {
    float others = MARCH_DONE;
#if SLOTS > 1
    others = min(others, OTHER_KEY_s1);
#endif
#if SLOTS > 2
    others = min(others, OTHER_KEY_s2);
#endif
#if SLOTS > 3
    others = min(others, OTHER_KEY_s3);
#endif
    while (march_front_s0() < MARCH_DONE && OWN_KEY_s0 <= others &&
           result.a < params_s0.early_termination_alpha) {
      result += (1.0 - result.a) * march_segment_s0();
    }
  }
#if SLOTS > 1
  {
    float others = MARCH_DONE;
#if SLOTS > 0
    others = min(others, OTHER_KEY_s0);
#endif
#if SLOTS > 2
    others = min(others, OTHER_KEY_s2);
#endif
#if SLOTS > 3
    others = min(others, OTHER_KEY_s3);
#endif
    while (march_front_s1() < MARCH_DONE && OWN_KEY_s1 <= others &&
           result.a < params_s0.early_termination_alpha) {
      result += (1.0 - result.a) * march_segment_s1();
    }
  }
#endif
#if SLOTS > 2
  {
    float others = MARCH_DONE;
#if SLOTS > 0
    others = min(others, OTHER_KEY_s0);
#endif
#if SLOTS > 1
    others = min(others, OTHER_KEY_s1);
#endif
#if SLOTS > 3
    others = min(others, OTHER_KEY_s3);
#endif
    while (march_front_s2() < MARCH_DONE && OWN_KEY_s2 <= others &&
           result.a < params_s0.early_termination_alpha) {
      result += (1.0 - result.a) * march_segment_s2();
    }
  }
#endif
#if SLOTS > 3
  {
    float others = MARCH_DONE;
#if SLOTS > 0
    others = min(others, OTHER_KEY_s0);
#endif
#if SLOTS > 1
    others = min(others, OTHER_KEY_s1);
#endif
#if SLOTS > 2
    others = min(others, OTHER_KEY_s2);
#endif
    while (march_front_s3() < MARCH_DONE && OWN_KEY_s3 <= others &&
           result.a < params_s0.early_termination_alpha) {
      result += (1.0 - result.a) * march_segment_s3();
    }
  }
#endif
}

/* One cut of the ray where volumes overlap: from the earliest point not yet integrated
 * to the nearest end of a segment that holds it or the nearest entry of a volume not yet
 * entered; every volume inside integrates its part, and the parts are combined. */
void refill_all()
{
  march_refill_s0();
#if SLOTS > 1
  march_refill_s1();
#endif
#if SLOTS > 2
  march_refill_s2();
#endif
#if SLOTS > 3
  march_refill_s3();
#endif
}

void shared_cut()
{
  /* every march was refilled at the top of the loop turn (solo runs refill their own) */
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
    return;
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
}

bool marching()
{
  bool any = march_front_s0() < MARCH_DONE;
#if SLOTS > 1
  any = any || march_front_s1() < MARCH_DONE;
#endif
#if SLOTS > 2
  any = any || march_front_s2() < MARCH_DONE;
#endif
#if SLOTS > 3
  any = any || march_front_s3() < MARCH_DONE;
#endif
  return any && result.a < params_s0.early_termination_alpha;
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
  result = vec4(0.0);
  while (marching()) {
    refill_all();
    solo_runs();
#if !ORDERED
    if (marching()) {
      shared_cut();
    }
#endif
  }
  out_colour = result;
}
