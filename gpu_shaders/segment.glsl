/* SPDX-License-Identifier: GPL-3.0-or-later */
/* The whole segment: DVR (lit when shading is on) and, outside DVR mode, the isosurfaces
 * crossed, front to back. Premultiplied colour.
 * Requires: classification.glsl, lighting.glsl when USES_GRADIENT,
 * scattering.glsl when SCATTERING.
 * Reads: MODE, SHADING, SCATTERING, COLOUR_FIELD. */

/* The main field's colour tinted by the smoke's per-voxel colour (COLOUR_FIELD), taken at
 * the segment's midpoint: RGB premultiplied by A, both interpolated, then divided, as
 * Cycles reads a fluid domain's "color" attribute (core/reference_media.colour_at). Only
 * the colour changes: the extinction is the smoke's own. */
vec4 tinted(vec4 segment, vec3 pf, vec3 pb)
{
#if COLOUR_FIELD
  vec4 c = texture(colour_volume, volume_axes(texture_coordinate(0.5 * (pf + pb))));
  vec3 colour = (c.a > 1e-6) ? c.rgb / c.a : c.rgb;
  return vec4(segment.rgb * colour, segment.a);
#else
  return segment;
#endif
}

/* The DVR part, lit when shading is on or scattering its lights (scattering.glsl): only the
 * main field is lit (and tinted), the emission field is added after (fire glows, it is not
 * lit). */
vec4 shaded_dvr_segment(Ray ray, vec3 pf, vec3 pb, float sf, float sb, float length,
                        inout SampleGradient gf, inout SampleGradient gb)
{
#if SCATTERING
  return with_emission(tinted(scattered_segment(main_segment(pf, pb, sf, sb, length), ray,
                                                pf, pb), pf, pb), pf, pb, length);
#elif SHADING
  return with_emission(tinted(lit_segment(main_segment(pf, pb, sf, sb, length), ray, pf, pb,
                                          gf, gb), pf, pb), pf, pb, length);
#else
  return with_emission(tinted(main_segment(pf, pb, sf, sb, length), pf, pb), pf, pb, length);
#endif
}

/* The whole segment: DVR (lit when shading is on) and, outside DVR mode, the first
 * isosurface the ray crosses in it (paper §5.3: one table lookup for any number of
 * surfaces), with the DVR split exactly around it. Premultiplied RGBA. `gf`, `gb`: the
 * gradients at pf and pb, filled in where they are computed. */
vec4 integrate_segment(Ray ray, vec3 pf, vec3 pb, float sf, float sb, float length,
                       inout SampleGradient gf, inout SampleGradient gb)
{
#if MODE == MODE_DVR
  return shaded_dvr_segment(ray, pf, pb, sf, sb, length, gf, gb);
#else
  /* Nearest texel: a hit/miss decision must not be blended. Consecutive segments share
   * their sample, so the closed-front/open-back rule of the table hits a surface once. */
  float n = params.iso_table_size;
  ivec2 texel = ivec2(floor(vec2(sb, sf) * (n - 1.0) + 0.5));
  vec4 surface = texelFetch(iso_table, texel, 0);
  if (surface.a <= 0.0) {
    return shaded_dvr_segment(ray, pf, pb, sf, sb, length, gf, gb);
  }
  float weight = texelFetch(iso_weight, texel, 0).r;
  vec3 gradient_front = gradient_of(gf, pf);
  vec3 gradient_back = gradient_of(gb, pb);
  vec3 p_iso = mix(pf, pb, weight);
  float s_iso = mix(sf, sb, weight);
  vec4 lit = vec4(surface.rgb * lighting_factor(mix(gradient_front, gradient_back, weight), ray)
                  * surface.a, surface.a);
#  if MODE == MODE_MIXED
  /* The scalar is linear along the segment, so its parts before and after the surface are
   * segments of their own: exact table lookups, not an approximation. */
  vec4 front = main_segment(pf, p_iso, sf, s_iso, weight * length);
  vec4 back = main_segment(p_iso, pb, s_iso, sb, (1.0 - weight) * length);
#    if SHADING
  vec3 gradient_iso = gradient_at(p_iso);
  front.rgb *= lighting_factor(0.5 * (gradient_front + gradient_iso), ray);
  back.rgb *= lighting_factor(0.5 * (gradient_iso + gradient_back), ray);
#    endif
  front = with_emission(tinted(front, pf, p_iso), pf, p_iso, weight * length);
  back = with_emission(tinted(back, p_iso, pb), p_iso, pb, (1.0 - weight) * length);
  vec4 result = front + (1.0 - front.a) * lit;
  return result + (1.0 - result.a) * back;
#  else
  return lit;
#  endif
#endif
}
