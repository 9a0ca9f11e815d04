/* SPDX-License-Identifier: GPL-3.0-or-later */
/* One slab of a slab stack (object-aligned or view-aligned; they differ only in the plane
 * function). The pixel's ray is cut by the slab's front and back planes, clipped to the box and
 * the scene depth, and the segment between the two cut points is integrated: sf on the front
 * slice, sb at the same ray's point on the back slice. Over-blending composites the slabs.
 * Requires: segment.glsl. */
void main()
{
  Ray ray = pixel_ray();
  vec2 interval = box_interval(ray);
  float t_end = min(interval.y, scene_distance(ray));

  float q_front = params.slab_far_front - float(slab_index) * params.slab_spacing;
  float q_back = q_front + params.slab_spacing;
  vec3 origin = (params.world_to_object * vec4(ray.origin, 1.0)).xyz;
  vec3 direction = mat3(params.world_to_object) * ray.direction;
  float q_origin = dot(params.slab_plane.xyz, origin) + params.slab_plane.w;
  float q_rate = dot(params.slab_plane.xyz, direction);
  if (abs(q_rate) < 1e-8) {
    discard; /* ray parallel to the slabs */
  }
  float t_a = (q_front - q_origin) / q_rate;
  float t_b = (q_back - q_origin) / q_rate;
  float t_front = max(min(t_a, t_b), interval.x);
  float t_back = min(max(t_a, t_b), t_end);
  if (t_front >= t_back) {
    discard;
  }
  vec3 p_front = object_point(ray, t_front);
  vec3 p_back = object_point(ray, t_back);
  SampleGradient g_front = SampleGradient(vec3(0.0), false);
  SampleGradient g_back = g_front;
  out_colour = integrate_segment(ray, p_front, p_back, scalar_at(p_front), scalar_at(p_back),
                                 t_back - t_front, g_front, g_back);
}
