/* SPDX-License-Identifier: GPL-3.0-or-later */
/* The scalar field's gradient, computed from the scalar texture itself (no gradient texture).
 *
 * It is exactly the gradient of core.shading: per-voxel central differences (one-sided on the
 * border voxels, 0 along an axis of size 1), interpolated trilinearly with clamp-to-edge.
 * Along one axis, at voxel coordinate i (clamped to [0, n-1]) with S the filtered fetch:
 *
 * - inside, 1 <= i <= n-2: interpolating central differences is the central difference of
 *   the interpolated field, sum_c w_c (s[c+1] - s[c-1]) = S(i+1) - S(i-1), because the
 *   shifted points have the same weights;
 * - before voxel 1, i < 1: the interpolated value (1-i)(s1-s0) + i(s2-s0)/2, times 2, is
 *   (2-i)(S(1 + i/(2-i)) - S(0)): one fetch between voxels 1 and 2, one at voxel 0 (which
 *   S(i-1) clamps to);
 * - after voxel n-2 the mirror image; with n = 2 both at once (the factor is then 2).
 *
 * So every axis costs two fetches, wherever the point is, with no branch (a GPU running a
 * branch for some pixels of a group pays for it in all of them). The other axes' weights
 * are the same in both fetches, so the rule holds per axis.
 *
 * Needs `volume_texture` (FLOAT_3D, linear filtering, EXTEND); `uv` is in the data's axes.
 * Requires: volume_axes.glsl. */

float gradient_fetch(vec3 uv)
{
  return texture(volume_texture, volume_axes(uv)).r;
}

/* Object-space gradient (per unit length) at texture coordinate `uv` of a box `box_size`
 * object units wide. */
vec3 scalar_gradient(vec3 uv, vec3 box_size)
{
  vec3 n = volume_axes(vec3(textureSize(volume_texture, 0)));
  vec3 i = clamp(uv * n - 0.5, vec3(0.0), n - 1.0); /* voxel coordinate, clamp-to-edge */
  vec3 j = (n - 1.0) - i;                            /* the same from the far end */
  vec3 near = vec3(lessThan(i, vec3(1.0)));
  vec3 far = vec3(lessThan(j, vec3(1.0)));
  vec3 plus = mix(i + 1.0, 1.0 + i / max(2.0 - i, 1.0), near);
  vec3 minus = mix(i - 1.0, n - 2.0 - j / max(2.0 - j, 1.0), far);
  vec3 factor = 1.0 + near * (1.0 - i) + far * (1.0 - j);
  vec3 at = (i + 0.5) / n; /* the clamped point */
  vec3 plus_uv = (plus + 0.5) / n;
  vec3 minus_uv = (minus + 0.5) / n;
  vec3 difference = vec3(
      gradient_fetch(vec3(plus_uv.x, at.yz)) - gradient_fetch(vec3(minus_uv.x, at.yz)),
      gradient_fetch(vec3(at.x, plus_uv.y, at.z)) - gradient_fetch(vec3(at.x, minus_uv.y, at.z)),
      gradient_fetch(vec3(at.xy, plus_uv.z)) - gradient_fetch(vec3(at.xy, minus_uv.z)));
  return factor * difference * n / (2.0 * box_size);
}
