/* SPDX-License-Identifier: GPL-3.0-or-later */
/* The ray caster's march state through one volume (RAYCAST, gpu_shaders/features/frame.py):
 * segments front to back from the box entry, the last one shortened to the exit (or the
 * scene depth). Segments are either a fixed length d, or end where the ray crosses the
 * voxel-centre planes of one object axis (slab_spacing > 0: the planes
 * q = slab_far_front + k * slab_spacing).
 *
 * The march is a small state machine over global state (march_begin, march_front,
 * march_back, march_mid; march_integration.glsl integrates it), so one program can march
 * several volumes at once: the interleaved pass (interleaved_frag.glsl) compiles this file
 * once per volume with every top-level name suffixed (variants.InterleavedVariant) and cuts
 * every volume's segments where another's begin or end. raycast_frag.glsl marches one
 * volume, a segment per loop turn.
 * Requires: rays.glsl, scattering.glsl when SCATTERING && SPLIT_SEGMENTS.
 * Reads: SPLIT_SEGMENTS, SCATTERING. */

/* Distance to the next voxel-centre plane beyond t (capped at the longest length the plan's
 * table range serves, for rays nearly parallel to the planes). */
float next_plane_distance(Ray ray, float t, float q_origin, float q_rate)
{
  float spacing = params.slab_spacing;
  float q = q_origin + t * q_rate;
  float k = (q - params.slab_far_front) / spacing;
  /* strictly beyond the current position, robust when t sits on a plane */
  float next = (q_rate > 0.0) ? floor(k + 1e-4) + 1.0 : ceil(k - 1e-4) - 1.0;
  float q_next = params.slab_far_front + next * spacing;
  /* whatever the classification, from the plan (not from a table that may be stale) */
  float longest = params.max_segment_length;
  return min((q_next - q) / q_rate, longest);
}

/* Where the march is: the part [t_front, t_back] of the current piece still to integrate,
 * the samples (and gradients, computed when first needed) at both ends, and the ray's
 * stepping. */
struct RayMarch {
  float t_end;
  float q_origin;
  float q_rate;
  bool on_planes;
  int segments_left; /* segments not yet begun */
  bool done;
  bool refill;        /* the next segment's samples are still to be fetched */
  float t_front;
  vec3 p_front;
  float s_front;
  SampleGradient g_front;
  float t_back;
  vec3 p_back;
  float s_back;
  SampleGradient g_back;
#if SPLIT_SEGMENTS
  bool first_half;     /* the piece is the segment's first half; its back is the midpoint */
  float t_segment_end; /* the segment's back sample, the end of its second half */
  vec3 p_segment_end;
  float s_segment_end;
#endif
};

Ray march_ray;
RayMarch march;

/* Fetch the back sample of the segment from the piece's front to `t_back` (and its midpoint
 * with SPLIT_SEGMENTS): its first piece. */
void begin_segment(float t_back)
{
  t_back = min(t_back, march.t_end);
  vec3 p_back = object_point(march_ray, t_back);
  float s_back = scalar_at(p_back); /* each sample is fetched once and shared */
  march.segments_left -= 1;
  march.g_back = SampleGradient(vec3(0.0), false);
#if SPLIT_SEGMENTS
  march.first_half = true;
  march.t_segment_end = t_back;
  march.p_segment_end = p_back;
  march.s_segment_end = s_back;
  march.t_back = 0.5 * (march.t_front + t_back);
  march.p_back = 0.5 * (march.p_front + p_back); /* the map to object space is affine */
  march.s_back = scalar_at(march.p_back);
#  if SCATTERING
  segment_light = in_scattered(march_ray, march.p_back);
#  endif
#else
  march.t_back = t_back;
  march.p_back = p_back;
  march.s_back = s_back;
#endif
}

/* The piece is integrated: its back becomes the front of the next one. */
void next_piece_deferred()
{
  march.t_front = march.t_back;
  march.p_front = march.p_back;
  march.s_front = march.s_back;
  march.g_front = march.g_back;
#if SPLIT_SEGMENTS
  if (march.first_half) {
    march.first_half = false;
    march.t_back = march.t_segment_end;
    march.p_back = march.p_segment_end;
    march.s_back = march.s_segment_end;
    march.g_back = SampleGradient(vec3(0.0), false);
    return;
  }
#endif
  if (march.segments_left <= 0 || march.t_front >= march.t_end) {
    march.done = true;
    return;
  }
  march.refill = true; /* the next segment's samples are fetched by march_refill */
}

/* Fetch the next segment's samples where a piece ended on a segment's end. The interleaved
 * pass calls this once per volume per loop turn rather than inside every part: a SIMD
 * rasteriser runs an `if`'s body wherever any lane takes it, so fetches inside the parts
 * would be paid twice a turn. */
void march_refill()
{
  if (march.refill) {
    march.refill = false;
    begin_segment(march.t_front + (march.on_planes ? next_plane_distance(march_ray,
                                                                          march.t_front,
                                                                          march.q_origin,
                                                                          march.q_rate)
                                                    : params.segment_length));
  }
}

/* The piece is integrated: its back becomes the front of the next one (samples fetched). */
void next_piece()
{
  next_piece_deferred();
  march_refill();
}

/* Start at the box entry (jittered or on the first voxel plane); false when the pixel's ray
 * misses the box or the opaque scene is in front of it. */
bool march_begin()
{
  march_ray = pixel_ray();
  Ray ray = march_ray;
  vec2 interval = box_interval(ray);
  march.t_end = min(interval.y, scene_distance(ray));
  march.done = true;
  march.refill = false;
  if (interval.x >= march.t_end) {
    return false;
  }
  march.done = false;
  vec3 origin_object = (params.world_to_object * vec4(ray.origin, 1.0)).xyz;
  march.q_origin = dot(params.slab_plane.xyz, origin_object) + params.slab_plane.w;
  march.q_rate = dot(params.slab_plane.xyz, mat3(params.world_to_object) * ray.direction);
  march.on_planes = params.slab_spacing > 0.0 && abs(march.q_rate) > 1e-6;
  march.segments_left = int(params.max_segments);
  march.t_front = interval.x;
  march.p_front = object_point(ray, march.t_front);
  march.s_front = scalar_at(march.p_front);
  march.g_front = SampleGradient(vec3(0.0), false);
  if (march.on_planes) {
    begin_segment(march.t_front +
                  next_plane_distance(ray, march.t_front, march.q_origin, march.q_rate));
  }
  else {
    /* Jitter shortens the first segment by a per-pixel fraction: banding becomes noise. */
    begin_segment(march.t_front +
                  params.segment_length *
                      ((params.jitter > 0.5) ? 1.0 - pixel_hash(gl_FragCoord.xy) : 1.0));
  }
  return true;
}

/* Where the part still to integrate begins; INFINITE_DISTANCE once the march is done. */
float march_front()
{
  return march.done ? INFINITE_DISTANCE : march.t_front;
}

/* Where the current segment ends (the cuts of the interleaved pass are whole segments: a
 * loop turn per piece would cost half as much again under llvmpipe). */
float march_back()
{
#if SPLIT_SEGMENTS
  return march.t_segment_end;
#else
  return march.t_back;
#endif
}

/* The midpoint of the current segment (the ordered interleaving's key); INFINITE_DISTANCE
 * once the march is done. */
float march_mid()
{
  return march.done ? INFINITE_DISTANCE : 0.5 * (march.t_front + march_back());
}
