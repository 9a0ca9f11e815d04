/* SPDX-License-Identifier: GPL-3.0-or-later */
/* Red = the volume at data coordinates (uv, slice_depth); green/blue echo uv for orientation
 * checks. */
void main()
{
  float value = texture(volume_texture, volume_axes(vec3(uv, slice_depth))).r;
  out_colour = vec4(value, uv, 1.0);
}
