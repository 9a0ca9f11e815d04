/* SPDX-License-Identifier: GPL-3.0-or-later */
/* Single scattering of the scene's lights (core/scattering.py is the definition): the
 * segment's pre-integrated colour is its scattering coefficient integrated along the
 * segment (the ramp's own table when the albedo comes from the ramp, albedo x alpha for an
 * albedo colour), times the light arriving at the segment's midpoint: each light's
 * irradiance, Henyey-Greenstein phase and shadow (its light-transmittance volume), plus
 * the world's ambient. Taking the light constant over one segment is the approximation
 * (docs/design.md §10). Requires: rays.glsl; SCATTERING, LIGHT_COUNT. */

#define PI_4 12.566370614359172

float henyey_greenstein(float cos_theta, float g)
{
  float denominator = 1.0 + g * g - 2.0 * g * cos_theta;
  return (1.0 - g * g) / (PI_4 * denominator * sqrt(denominator));
}

/* Irradiance of one light at world point p (no shadow) and the unit vector toward it. */
vec3 light_irradiance(vec4 light_vector, vec4 radiance, vec4 axis, vec3 p, out vec3 to_light)
{
  if (light_vector.w < 0.5) { /* sun: the same everywhere */
    to_light = -light_vector.xyz;
    return radiance.rgb;
  }
  vec3 offset = light_vector.xyz - p;
  float distance_squared = max(dot(offset, offset), 1e-12);
  to_light = offset * inversesqrt(distance_squared);
  float falloff = 1.0 / (PI_4 * max(distance_squared, 1e-12));
  if (light_vector.w > 1.5) { /* spot: the cone, its edge smoothed over the blend */
    float cos_angle = dot(-to_light, axis.xyz);
    float x = (radiance.w > 0.0) ? clamp((cos_angle - axis.w) / radiance.w, 0.0, 1.0)
                                 : float(cos_angle > axis.w);
    falloff *= x * x * (3.0 - 2.0 * x);
  }
  return radiance.rgb * falloff;
}

/* One light's in-scattered radiance per unit scattering coefficient at world point p:
 * irradiance x phase x ``shadow`` (the light's transmittance there). */
vec3 light_term(vec4 light_vector, vec4 radiance, vec4 axis, vec3 p, Ray ray, float g,
                float shadow)
{
  vec3 to_light;
  vec3 irradiance = light_irradiance(light_vector, radiance, axis, p, to_light);
  return irradiance * (henyey_greenstein(dot(to_light, ray.direction), g) * shadow);
}

/* Where box coordinate uv falls in a light-transmittance texture of ``size`` texels: they
 * carry one texel beyond each face (core/light_volume.py with_face_texels), so that the
 * lookup is right up to the faces; the box spans the inner ones. */
vec3 light_texel_coordinate(vec3 uv, ivec3 size)
{
  vec3 n = vec3(size);
  return (uv * (n - 2.0) + 1.0) / n;
}

/* In-scattered radiance per unit scattering coefficient at object point p seen along the
 * ray: the world's ambient and each light, written out (each samples its own transmittance
 * texture). */
vec3 in_scattered(Ray ray, vec3 p)
{
  vec3 world = (params.object_to_world * vec4(p, 1.0)).xyz;
  vec3 uv = volume_axes(texture_coordinate(p));
  float g = params.ambient_radiance.w;
  vec3 total = params.ambient_radiance.rgb;
#if LIGHT_COUNT > 0
  total += light_term(params.light_0_vector, params.light_0_radiance, params.light_0_axis,
                      world, ray, g,
                      texture(light_transmittance_0, light_texel_coordinate(
                          uv, textureSize(light_transmittance_0, 0))).r);
#endif
#if LIGHT_COUNT > 1
  total += light_term(params.light_1_vector, params.light_1_radiance, params.light_1_axis,
                      world, ray, g,
                      texture(light_transmittance_1, light_texel_coordinate(
                          uv, textureSize(light_transmittance_1, 0))).r);
#endif
#if LIGHT_COUNT > 2
  total += light_term(params.light_2_vector, params.light_2_radiance, params.light_2_axis,
                      world, ray, g,
                      texture(light_transmittance_2, light_texel_coordinate(
                          uv, textureSize(light_transmittance_2, 0))).r);
#endif
#if LIGHT_COUNT > 3
  total += light_term(params.light_3_vector, params.light_3_radiance, params.light_3_axis,
                      world, ray, g,
                      texture(light_transmittance_3, light_texel_coordinate(
                          uv, textureSize(light_transmittance_3, 0))).r);
#endif
  return total;
}

#if SPLIT_SEGMENTS
/* The split ray caster evaluates the light once per segment, at its midpoint (the sample
 * both halves share), when it begins the segment (raycast_march.glsl): the halves and any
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
  vec3 coefficient = (params.albedo.w > 0.5) ? segment.rgb : params.albedo.rgb * segment.a;
  return vec4(coefficient * light, segment.a);
}
