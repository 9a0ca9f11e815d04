/* SPDX-License-Identifier: GPL-3.0-or-later */
/* Single scattering of the scene's lights (SCATTERING, gpu_shaders/features/scattering.py;
 * core/scattering.py is the definition): the segment's pre-integrated colour is its
 * scattering coefficient integrated along the segment (the ramp's own table when the
 * albedo comes from the ramp, albedo x alpha for an albedo colour), times the light
 * arriving at the segment's midpoint: each light's (lights.glsl) plus the world's ambient.
 * Taking the light constant over one segment is the approximation (docs/design.md §10).
 * Requires: rays.glsl, lights.glsl when LIGHT_COUNT > 0.
 * Reads: LIGHT_COUNT, SPLIT_SEGMENTS. */

/* In-scattered radiance per unit scattering coefficient at object point p seen along the
 * ray: the world's ambient and each light. */
vec3 in_scattered(Ray ray, vec3 p)
{
  vec3 total = params.ambient_radiance.rgb;
#if LIGHT_COUNT > 0
  vec3 world = (params.object_to_world * vec4(p, 1.0)).xyz;
  total = with_lights(total, ray, world, volume_axes(texture_coordinate(p)),
                      params.anisotropy);
#endif
  return total;
}

#if SPLIT_SEGMENTS
/* The split ray caster evaluates the light once per segment, at its midpoint (the sample
 * both halves share), when it begins the segment (march_state.glsl): the halves and any
 * cut parts of the segment use it. Once per half would double the lit frame's extra cost
 * under llvmpipe for no visible gain (the light is smooth across one voxel). */
vec3 segment_light;
#endif

/* A DVR segment from pf to pb lit by scattering: the coefficient integrated over the
 * segment times the light at its midpoint. */
vec4 scattered_segment(vec4 segment, Ray ray, vec3 pf, vec3 pb)
{
#if SPLIT_SEGMENTS
  vec3 light = segment_light;
#else
  vec3 light = in_scattered(ray, 0.5 * (pf + pb));
#endif
  vec3 coefficient = (params.albedo_from_ramp > 0.5) ? segment.rgb
                                                       : params.albedo.rgb * segment.a;
  return vec4(coefficient * light, segment.a);
}
