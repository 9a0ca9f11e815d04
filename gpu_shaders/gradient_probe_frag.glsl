/* SPDX-License-Identifier: GPL-3.0-or-later */
/* The gradient of gradient.glsl at the texture coordinates held in `probe_points` (one point
 * per target pixel, xyz), written as the pixel's xyz: a debugging view and the test that pins
 * the shader's gradient to core.shading.gradient_grid. */
void main()
{
  vec3 uv = texelFetch(probe_points, ivec2(gl_FragCoord.xy), 0).xyz;
  out_colour = vec4(scalar_gradient(uv, box_size), 1.0);
}
