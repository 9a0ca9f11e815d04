/* The scalar field's gradient, computed from the scalar texture itself (no gradient texture).
 *
 * It is exactly the gradient of core.shading: per-voxel central differences (one-sided on the
 * border voxels, 0 along an axis of size 1), interpolated trilinearly with clamp-to-edge.
 * Interpolating central differences is a central difference of the interpolated field: with
 * the trilinear weights w_c of the point,
 *     sum_c w_c (s[c + e] - s[c - e]) = S(p + e) - S(p - e),
 * where S is the filtered fetch and e one voxel along the axis (the shifted point has the
 * same weights). So one axis costs two filtered fetches. Clamping the point to the texel
 * centres first gives the clamp-to-edge rule of the interpolated gradient. A border voxel's
 * one-sided difference is twice the clamped central difference that S(p +- e) gives there,
 * so inside the first and last voxel interval the border voxel's weight times the rest,
 * (s[1] - s[0]) or (s[n-1] - s[n-2]), is added: two more fetches, only in those intervals.
 *
 * Needs `volume_texture` (FLOAT_3D, linear filtering, EXTEND) and volume_axes.glsl; `uv` is in
 * the data's axes. */

float gradient_fetch(vec3 uv)
{
  return texture(volume_texture, volume_axes(uv)).r;
}

/* The border terms of one axis (the component of `unit` that is 1) at the clamped `uv`:
 * voxel coordinate `i` in [0, last] along it, half a texel is `half_texel`. */
float border_difference(vec3 uv, vec3 unit, float i, float last, vec3 half_texel)
{
  float difference = 0.0;
  vec3 across = uv * (1.0 - unit); /* uv with this axis' coordinate zeroed */
  float h = dot(half_texel, unit);
  if (i < 1.0) { /* the interval after voxel 0: (1 - i)(s[1] - s[0]) */
    difference += (1.0 - i) * (gradient_fetch(across + 3.0 * h * unit) -
                               gradient_fetch(across + h * unit));
  }
  if (i > last - 1.0) { /* the interval before voxel n-1: (i - (n-2))(s[n-1] - s[n-2]) */
    difference += (i - (last - 1.0)) * (gradient_fetch(across + (1.0 - h) * unit) -
                                        gradient_fetch(across + (1.0 - 3.0 * h) * unit));
  }
  return difference;
}

/* Object-space gradient (per unit length) at texture coordinate `uv` of a box `box_size`
 * object units wide. */
vec3 scalar_gradient(vec3 uv, vec3 box_size)
{
  vec3 n = volume_axes(vec3(textureSize(volume_texture, 0)));
  vec3 half_texel = 0.5 / n;
  uv = clamp(uv, half_texel, 1.0 - half_texel);
  vec3 texel = 2.0 * half_texel;
  vec3 difference = vec3(
      gradient_fetch(uv + vec3(texel.x, 0.0, 0.0)) - gradient_fetch(uv - vec3(texel.x, 0.0, 0.0)),
      gradient_fetch(uv + vec3(0.0, texel.y, 0.0)) - gradient_fetch(uv - vec3(0.0, texel.y, 0.0)),
      gradient_fetch(uv + vec3(0.0, 0.0, texel.z)) - gradient_fetch(uv - vec3(0.0, 0.0, texel.z)));
  vec3 index = uv * n - 0.5; /* voxel coordinate in [0, n - 1] */
  vec3 last = n - 1.0;
  if (any(lessThan(index, vec3(1.0))) || any(greaterThan(index, last - 1.0))) {
    difference.x += border_difference(uv, vec3(1.0, 0.0, 0.0), index.x, last.x, half_texel);
    difference.y += border_difference(uv, vec3(0.0, 1.0, 0.0), index.y, last.y, half_texel);
    difference.z += border_difference(uv, vec3(0.0, 0.0, 1.0), index.z, last.z, half_texel);
  }
  return difference * n / (2.0 * box_size);
}
