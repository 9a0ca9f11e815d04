/* SPDX-License-Identifier: GPL-3.0-or-later */
/* An area light (AREA_LIGHTS, gpu_shaders/features/area_light.py; core/scattering.Light is
 * the definition): a one-sided Lambertian rectangle centre +- area_u +- area_v of radiance
 * P / (pi A), as Cycles gives it; the light reaching a point is that radiance times the
 * solid angle the rectangle subtends there, 0 behind it.
 * Requires: nothing. */

/* Solid angle of the triangle a, b, c seen from the origin (Van Oosterom and Strackee),
 * the determinant taken from the edges, so a far triangle loses no precision. */
float triangle_solid_angle(vec3 a, vec3 b, vec3 c)
{
  float la = length(a);
  float lb = length(b);
  float lc = length(c);
  float det = abs(dot(a, cross(b - a, c - a)));
  float dots = dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la;
  return 2.0 * atan(det, la * lb * lc + dots);
}

/* The light arriving from light k's rectangle (params.lights[k]) at the point ``offset`` =
 * centre - point away. */
vec3 area_irradiance(int k, vec3 offset)
{
  if (dot(offset, params.lights[k].direction.xyz) >= 0.0) {
    return vec3(0.0); /* behind the light: it shines one way */
  }
  vec3 u = params.lights[k].area_u.xyz;
  vec3 v = params.lights[k].area_v.xyz;
  vec3 a = offset - u - v;
  vec3 c = offset + u + v;
  float omega = triangle_solid_angle(a, offset + u - v, c) +
                triangle_solid_angle(a, c, offset - u + v);
  /* pi A = 4 pi |u x v| */
  return params.lights[k].radiance.rgb * (omega / (12.566370614359172 * length(cross(u, v))));
}
