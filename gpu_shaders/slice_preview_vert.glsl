/* SPDX-License-Identifier: GPL-3.0-or-later */
/* Full-screen quad from (-1,-1)..(1,1); uv runs 0..1 across the target, texel centres of the
 * target land on uv = (i + 0.5) / size. */
void main()
{
  uv = position * 0.5 + 0.5;
  gl_Position = vec4(position, 0.0, 1.0);
}
