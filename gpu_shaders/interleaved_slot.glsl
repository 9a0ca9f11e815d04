/* SPDX-License-Identifier: GPL-3.0-or-later */
/* One volume's share of the interleaved pass (interleaved_frag.glsl), written for one
 * volume: compiled once per volume after its march, every top-level name suffixed like
 * the march's (_s0 .. _s3, variants.InterleavedVariant), so the pass calls slot k's steps
 * as slot_*_s<k>.
 *
 * ORDERED (the scene's Overlapping Volumes: Fast): no cuts; the volume whose next segment
 * has the nearest midpoint is integrated, its whole segment composited over the others'
 * (exact opacity, a colour error second order in the segments' opacities, docs/design.md
 * §5), at about the sum of the volumes' costs. Otherwise a volume runs alone only while its
 * next segment ends before any other volume begins, and overlaps are cut (shared_cut).
 * Requires: march_integration.glsl.
 * Reads: ORDERED. */

/* What decides whether this volume runs alone: its own key against the others' keys. */
float slot_own_key()
{
#if ORDERED
  return march_mid();
#else
  return march_back();
#endif
}

float slot_other_key()
{
#if ORDERED
  return march_mid();
#else
  return march_front();
#endif
}

/* This volume alone, whole segments at a time (march_segment, also right from a cut
 * segment's rest), while its next segment ends before ``others`` (the other volumes'
 * nearest key), composited under ``result``: in a loop of its own, since a SIMD rasteriser
 * (llvmpipe) skips a loop no lane enters but runs the body of an `if` whenever any lane
 * takes it, so a loop is the only branch that saves work there (measured: a guarded first
 * step before each loop cost 1.6x -> 1.43x when removed). */
vec4 slot_solo_run(vec4 result, float others)
{
  while (march_front() < INFINITE_DISTANCE && slot_own_key() <= others &&
         result.a < params.early_termination_alpha) {
    result += (1.0 - result.a) * march_segment();
  }
  return result;
}
