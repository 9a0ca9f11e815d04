/* Pre-integrated ray caster: fixed-length segments front to back from the box entry, the
 * last one shortened to the exit (or the scene depth), early termination. */
void main()
{
  Ray ray = pixel_ray();
  vec2 interval = box_interval(ray);
  float t_end = min(interval.y, scene_distance(ray));
  if (interval.x >= t_end) {
    discard;
  }
  float step = params.segment.x;
  float t_front = interval.x;
  /* Jitter shortens the first segment by a per-pixel fraction: banding becomes noise. */
  float t_back = t_front + step * ((params.segment.y > 0.5) ? 1.0 - pixel_hash(gl_FragCoord.xy) : 1.0);
  vec3 p_front = object_point(ray, t_front);
  float s_front = scalar_at(p_front); /* each sample is fetched once and shared */
  vec4 result = vec4(0.0);
  int max_segments = int(params.viewport.w);
  for (int i = 0; i < max_segments; i++) {
    t_back = min(t_back, t_end);
    vec3 p_back = object_point(ray, t_back);
    float s_back = scalar_at(p_back);
    vec4 segment = integrate_segment(ray, p_front, p_back, s_front, s_back, t_back - t_front);
    result += (1.0 - result.a) * segment;
    if (result.a >= params.viewport.z || t_back >= t_end) {
      break;
    }
    t_front = t_back;
    p_front = p_back;
    s_front = s_back;
    t_back = t_front + step;
  }
  out_colour = result;
}
