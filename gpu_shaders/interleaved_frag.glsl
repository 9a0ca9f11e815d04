/* SPDX-License-Identifier: GPL-3.0-or-later */
/* The interleaved ray caster: up to four overlapping volumes in one pass, integrated in one
 * depth order. Each volume is its own march (march_state.glsl and march_integration.glsl,
 * compiled once per volume with the suffix _s0 .. _s3, its own uniform block, textures and
 * variant) and its own steps of this pass (interleaved_slot.glsl, the one-slot template).
 * Where a volume's next segment ends before any other volume begins, it runs alone
 * (solo_runs). Where segments overlap, the ray is cut wherever any volume's segment begins
 * or ends; on each cut every volume inside integrates its part (its scalar linear along its
 * own segment, so the cut changes nothing but table-lookup lengths), and the parts are
 * combined as media sharing the stretch (segment_math.combine_segments: optical depths add,
 * exact for homogeneous media), then composited front to back.
 *
 * Each line holding the slot mark (an at sign) is written once per volume, the mark
 * replaced by its slot number (variants.expand_slots): no dispatch on a slot index (a
 * switch in a loop made llvmpipe run every slot's integration under a mask, 9x the sum of
 * the volumes alone).
 * Requires: interleaved_slot.glsl, segment_math.glsl.
 * Reads: ORDERED. */

#define MARCH_DONE 1e29 /* march_front's INFINITE_DISTANCE (rays.glsl) is 1e30 */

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

/* The nearest key of the volumes other than ``slot`` (a constant at every call, so each
 * test folds away). */
float other_keys(int slot)
{
  float others = MARCH_DONE;
  if (slot != @) { others = min(others, slot_other_key_s@()); }
  return others;
}

/* Every volume whose next segment ends before any other volume's front runs alone. */
void solo_runs()
{
  result = slot_solo_run_s@(result, other_keys(@));
}

/* Fetch the next segment's samples where a piece ended on a segment's end. */
void refill_all()
{
  march_refill_s@();
}

/* One cut of the ray where volumes overlap: from the earliest point not yet integrated
 * to the nearest end of a segment that holds it or the nearest entry of a volume not yet
 * entered; every volume inside integrates its part, and the parts are combined. */
void shared_cut()
{
  /* every march was refilled at the top of the loop turn (solo runs refill their own) */
  float t = MARCH_DONE;
  t = min(t, march_front_s@());
  if (t >= MARCH_DONE) {
    return;
  }
  float cut = MARCH_DONE;
  cut = min(cut, (march_front_s@() > t) ? march_front_s@() : march_back_s@());
  segment_empty = true;
  if (march_front_s@() <= t) { add_part(march_part_s@(cut)); }
  result += (1.0 - result.a) * segment;
}

bool marching()
{
  bool any = false;
  any = any || march_front_s@() < MARCH_DONE;
  return any && result.a < params_s0.early_termination_alpha;
}

void main()
{
  /* every march begins (no short-circuit: each sets up its own state) */
  bool hit = false;
  hit = march_begin_s@() || hit;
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
