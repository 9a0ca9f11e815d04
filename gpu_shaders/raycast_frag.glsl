/* SPDX-License-Identifier: GPL-3.0-or-later */
/* Pre-integrated ray caster: segments front to back from the box entry, the last one
 * shortened to the exit (or the scene depth), early termination. Segments are either a fixed
 * length d, or end where the ray crosses the voxel-centre planes of one object axis
 * (slab_range.y > 0: the planes q = slab_range.x + k * slab_range.y). */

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

/* One segment of the march. Pre-integration assumes the scalar linear from the front to the
 * back sample, but the trilinear scalar along a ray is cubic between the voxel-centre planes
 * (and kinked where the ray crosses a cell face). With SPLIT_SEGMENTS the midpoint is
 * sampled as well and the two halves are integrated as segments of their own, each with one
 * table fetch: three to four times less error for one more voxel fetch (docs/design.md §5).
 * Always, not only where the midpoint departs from linear: a SIMD GPU (and llvmpipe) pays
 * for a branch that any pixel of a group takes, and most groups have one. */
vec4 ray_segment(Ray ray, vec3 p_front, vec3 p_back, float s_front, float s_back,
                 float length, inout SampleGradient g_front, inout SampleGradient g_back)
{
#if SPLIT_SEGMENTS
  vec3 p_mid = 0.5 * (p_front + p_back); /* the map to object space is affine */
  float s_mid = scalar_at(p_mid);
  SampleGradient g_mid = SampleGradient(vec3(0.0), false);
  vec4 front = integrate_segment(ray, p_front, p_mid, s_front, s_mid, 0.5 * length, g_front,
                                 g_mid);
  vec4 back = integrate_segment(ray, p_mid, p_back, s_mid, s_back, 0.5 * length, g_mid,
                                g_back);
  return front + (1.0 - front.a) * back;
#else
  return integrate_segment(ray, p_front, p_back, s_front, s_back, length, g_front, g_back);
#endif
}

void main()
{
  Ray ray = pixel_ray();
  vec2 interval = box_interval(ray);
  float t_end = min(interval.y, scene_distance(ray));
  if (interval.x >= t_end) {
    discard;
  }
  float step = params.segment_length;
  bool on_planes = params.slab_spacing > 0.0;
  vec3 origin_object = (params.world_to_object * vec4(ray.origin, 1.0)).xyz;
  float q_origin = dot(params.slab_plane.xyz, origin_object) + params.slab_plane.w;
  float q_rate = dot(params.slab_plane.xyz, mat3(params.world_to_object) * ray.direction);
  on_planes = on_planes && abs(q_rate) > 1e-6;
  float t_front = interval.x;
  float t_back;
  if (on_planes) {
    t_back = t_front + next_plane_distance(ray, t_front, q_origin, q_rate);
  }
  else {
    /* Jitter shortens the first segment by a per-pixel fraction: banding becomes noise. */
    t_back = t_front +
             step * ((params.jitter > 0.5) ? 1.0 - pixel_hash(gl_FragCoord.xy) : 1.0);
  }
  vec3 p_front = object_point(ray, t_front);
  float s_front = scalar_at(p_front); /* each sample is fetched once and shared */
  SampleGradient g_front = SampleGradient(vec3(0.0), false);
  vec4 result = vec4(0.0);
  int max_segments = int(params.max_segments);
  for (int i = 0; i < max_segments; i++) {
    t_back = min(t_back, t_end);
    vec3 p_back = object_point(ray, t_back);
    float s_back = scalar_at(p_back);
    SampleGradient g_back = SampleGradient(vec3(0.0), false);
    vec4 segment = ray_segment(ray, p_front, p_back, s_front, s_back, t_back - t_front,
                               g_front, g_back);
    result += (1.0 - result.a) * segment;
    if (result.a >= params.early_termination_alpha || t_back >= t_end) {
      break;
    }
    t_front = t_back;
    p_front = p_back;
    s_front = s_back;
    g_front = g_back;
    t_back = t_front + (on_planes ? next_plane_distance(ray, t_front, q_origin, q_rate) : step);
  }
  out_colour = result;
}
