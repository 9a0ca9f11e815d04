/* SPDX-License-Identifier: GPL-3.0-or-later */
/* 3D textures hold arrays indexed [x, y, z] in the arrays' own C order, uploaded without a
 * transposed copy (renderer/textures.py): the texture's s, t, r axes run along the data's
 * z, y, x. Every 3D-texture coordinate and size goes through this swap (it is its own
 * inverse).
 * Requires: nothing. */
vec3 volume_axes(vec3 v)
{
  return v.zyx;
}
