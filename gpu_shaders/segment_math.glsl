/* SPDX-License-Identifier: GPL-3.0-or-later */
/* Emission-absorption arithmetic of one segment: stable 1 - exp(-x), optical depth of an
 * opacity, the partial-segment rule, the homogeneous slab.
 * Requires: nothing. */

/* 1 - exp(-x) without cancellation for small x (GLSL has no expm1). */
float one_minus_exp(float x)
{
  return (x < 1e-3) ? x * (1.0 - x * (0.5 - x / 6.0)) : 1.0 - exp(-x);
}

/* -log(1 - a) without cancellation for small a. */
float optical_depth_of(float alpha)
{
  return (alpha < 1e-3) ? alpha * (1.0 + alpha * (0.5 + alpha / 3.0))
                        : -log(max(1.0 - alpha, 1e-30));
}

/* Partial-segment rule: a segment r times as long with the same composition:
 * alpha' = 1 - (1 - alpha)^r, C' = C * alpha' / alpha (limit r as alpha -> 0). */
vec4 rescale_segment(vec4 rgba, float r)
{
  float alpha = clamp(rgba.a, 0.0, 1.0);
  float scaled_alpha = one_minus_exp(r * optical_depth_of(alpha));
  float ratio = (alpha > 1e-7) ? scaled_alpha / alpha : r;
  return vec4(rgba.rgb * ratio, scaled_alpha);
}

/* g(x) = (1 - e^-x) / x with g(0) = 1: the mean transmittance over a homogeneous segment of
 * optical depth x. */
float mean_transmittance(float x)
{
  return (x < 1e-4) ? 1.0 - 0.5 * x : one_minus_exp(x) / x;
}

/* Two media in one segment from their separate premultiplied segments (each alone over the
 * same segment): core/media.combine_segments. Optical depths add; each medium's colour is
 * weighted by g(D) / g(D_k), exact for homogeneous media (an emitter without extinction
 * keeps its emission, attenuated by the other medium). */
vec4 combine_segments(vec4 a, vec4 b)
{
  float depth_a = optical_depth_of(clamp(a.a, 0.0, 1.0));
  float depth_b = optical_depth_of(clamp(b.a, 0.0, 1.0));
  float depth = depth_a + depth_b;
  float g = mean_transmittance(depth);
  return vec4(a.rgb * (g / mean_transmittance(depth_a)) + b.rgb * (g / mean_transmittance(depth_b)),
              one_minus_exp(depth));
}

/* Homogeneous segment of emission density `emission` and extinction `tau` over `length`. */
vec4 homogeneous_segment(vec3 emission, float tau, float length)
{
  float x = tau * length;
  float alpha = one_minus_exp(x);
  /* colour = emission / tau * alpha, written so tau -> 0 gives emission * length */
  float weight = (x > 1e-4) ? alpha / tau : length * (1.0 - 0.5 * x);
  return vec4(emission * weight, alpha);
}
