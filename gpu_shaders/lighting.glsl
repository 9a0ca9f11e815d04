/* SPDX-License-Identifier: GPL-3.0-or-later */
/* Gradients and Blinn-Phong lighting of segments (LIGHTING, gpu_shaders/features/
 * lighting.py; core/shading.py is the definition).
 * Requires: rays.glsl, gradient.glsl. */

/* World-space gradient of the scalar at an object-space point: the interpolated per-voxel
 * central differences of core.shading, computed from the scalar texture (gradient.glsl). */
vec3 gradient_at(vec3 point)
{
  vec3 object_gradient = scalar_gradient(texture_coordinate(point), params.box_size.xyz);
  return transpose(mat3(params.world_to_object)) * object_gradient;
}

/* Blinn-Phong factor f = ambient + diffuse max(n.l, 0) + specular max(n.h, 0)^shininess for
 * the normal -gradient; 1 where the gradient vanishes (no defined normal). */
float lighting_factor(vec3 gradient, Ray ray)
{
  float magnitude = length(gradient);
  if (magnitude < 1e-6) {
    return 1.0;
  }
  vec3 normal = -gradient / magnitude;
  vec3 to_eye = -ray.direction;
  if (params.two_sided > 0.5 && dot(normal, to_eye) < 0.0) {
    normal = -normal;
  }
  vec3 to_light = (params.headlight > 0.5) ? to_eye : params.light_direction.xyz;
  vec3 halfway = normalize(to_light + to_eye);
  return params.ambient + params.diffuse * max(dot(normal, to_light), 0.0) +
         params.specular * pow(max(dot(normal, halfway), 0.0), params.shininess);
}

/* A sample's gradient (rays.glsl SampleGradient), computed once. */
vec3 gradient_of(inout SampleGradient gradient, vec3 point)
{
  if (!gradient.known) {
    gradient.value = gradient_at(point);
    gradient.known = true;
  }
  return gradient.value;
}

/* Volume shading of a DVR segment: the colour times the lighting factor of the mean
 * gradient; a segment without colour (empty space) stays black, so it needs no gradient. */
vec4 lit_segment(vec4 segment, Ray ray, vec3 pf, vec3 pb, inout SampleGradient gf,
                 inout SampleGradient gb)
{
  if (any(notEqual(segment.rgb, vec3(0.0)))) {
    segment.rgb *= lighting_factor(0.5 * (gradient_of(gf, pf) + gradient_of(gb, pb)), ray);
  }
  return segment;
}
