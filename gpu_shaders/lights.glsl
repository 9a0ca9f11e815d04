/* SPDX-License-Identifier: GPL-3.0-or-later */
/* The scene's lights seen by a scattering volume (LIGHTS, gpu_shaders/features/lights.py;
 * core/scattering.Light is the definition): each light's irradiance (one branch per kind
 * of core.scattering.LIGHT_KINDS, compared with the generated LIGHT_<KIND> defines), its
 * Henyey-Greenstein phase and its shadow (its light-transmittance volume).
 * A kind's code is compiled only where the variant has such a light (SUN_LIGHTS,
 * POSITIONAL_LIGHTS: any other kind, SPOT_LIGHTS, AREA_LIGHTS): llvmpipe runs the code
 * after a branch every lane returned from (a sun-only frame 7% faster without the point
 * lights' code).
 * Requires: rays.glsl, area_light.glsl when AREA_LIGHTS.
 * Reads: LIGHT_COUNT, SUN_LIGHTS, POSITIONAL_LIGHTS, SPOT_LIGHTS, AREA_LIGHTS. */

#define PI_4 12.566370614359172

float henyey_greenstein(float cos_theta, float g)
{
  float denominator = 1.0 + g * g - 2.0 * g * cos_theta;
  return (1.0 - g * g) / (PI_4 * denominator * sqrt(denominator));
}

/* Irradiance of light k (params.lights[k]) at world point p (no shadow) and the unit vector
 * toward it. The light is named by its index, not passed: llvmpipe copies a struct argument
 * from the uniform block member by member, used or not (10% of a lit frame). */
vec3 light_irradiance(int k, vec3 p, out vec3 to_light)
{
  int kind = int(params.lights[k].kind);
#if SUN_LIGHTS
  if (kind == LIGHT_SUN) { /* the same everywhere */
    to_light = -params.lights[k].direction.xyz;
    return params.lights[k].radiance.rgb;
  }
#endif
#if !POSITIONAL_LIGHTS
  to_light = vec3(0.0, 0.0, 1.0); /* not reached: every light is a sun */
  return vec3(0.0);
#else
  vec3 offset = params.lights[k].position.xyz - p;
  float distance_squared = max(dot(offset, offset), 1e-12);
  to_light = offset * inversesqrt(distance_squared);
#  if AREA_LIGHTS
  if (kind == LIGHT_AREA) { /* its rectangle's solid angle (area_light.glsl) */
    return area_irradiance(k, offset);
  }
#  endif
  float falloff = 1.0 / (PI_4 * max(distance_squared, 1e-12));
#  if SPOT_LIGHTS
  if (kind == LIGHT_SPOT) { /* the cone, its edge smoothed over the blend */
    float cos_angle = dot(-to_light, params.lights[k].direction.xyz);
    float cos_half_angle = params.lights[k].cos_half_angle;
    float blend_width = params.lights[k].blend_width;
    float x = (blend_width > 0.0) ? clamp((cos_angle - cos_half_angle) / blend_width, 0.0, 1.0)
                                  : float(cos_angle > cos_half_angle);
    falloff *= x * x * (3.0 - 2.0 * x);
  }
#  endif
  return params.lights[k].radiance.rgb * falloff;
#endif
}

/* Light k's in-scattered radiance per unit scattering coefficient at world point p:
 * irradiance x phase x ``shadow`` (the light's transmittance there). */
vec3 light_term(int k, vec3 p, Ray ray, float g, float shadow)
{
  vec3 to_light;
  vec3 irradiance = light_irradiance(k, p, to_light);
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

/* ``total`` plus every light's term at world point ``world`` (texture coordinate ``uv``),
 * written out per light: each samples its own transmittance texture. */
vec3 with_lights(vec3 total, Ray ray, vec3 world, vec3 uv, float g)
{
#if LIGHT_COUNT > 0
  total += light_term(0, world, ray, g, texture(light_transmittance_0,
      light_texel_coordinate(uv, textureSize(light_transmittance_0, 0))).r);
#endif
#if LIGHT_COUNT > 1
  total += light_term(1, world, ray, g, texture(light_transmittance_1,
      light_texel_coordinate(uv, textureSize(light_transmittance_1, 0))).r);
#endif
#if LIGHT_COUNT > 2
  total += light_term(2, world, ray, g, texture(light_transmittance_2,
      light_texel_coordinate(uv, textureSize(light_transmittance_2, 0))).r);
#endif
#if LIGHT_COUNT > 3
  total += light_term(3, world, ray, g, texture(light_transmittance_3,
      light_texel_coordinate(uv, textureSize(light_transmittance_3, 0))).r);
#endif
  return total;
}
