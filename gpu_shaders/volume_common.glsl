/* SPDX-License-Identifier: GPL-3.0-or-later */
/* Rays, box clipping, scene depth and the per-segment emission-absorption integral for the
 * three classifications. Premultiplied colour everywhere, front to back within a segment. */

/* The enum ordinals (PRE_CLASSIFIED.., MODE_DVR..), the variant's CLASSIFICATION, MODE,
 * SHADING, SPLIT_SEGMENTS, USES_GRADIENT and USES_SCALAR are defined by
 * gpu_shaders/variants.py, and so is struct VolumeParams. */

const float INFINITE_DISTANCE = 1e30;

struct Ray {
  vec3 origin;    /* world: the eye (perspective) or the near-plane point (orthographic) */
  vec3 direction; /* world, unit length: t is a world-space distance */
  float t_near;   /* where the near and far clip planes cut the ray, as rasterised geometry */
  float t_far;
};

Ray pixel_ray()
{
  vec2 ndc = gl_FragCoord.xy / vec2(params.viewport_width, params.viewport_height) * 2.0 - 1.0;
  vec4 near_point = params.inverse_view_projection * vec4(ndc, -1.0, 1.0);
  vec4 far_point = params.inverse_view_projection * vec4(ndc, 1.0, 1.0);
  near_point /= near_point.w;
  far_point /= far_point.w;
  Ray ray;
  ray.origin = (params.perspective > 0.5) ? params.eye.xyz : near_point.xyz;
  ray.direction = normalize(far_point.xyz - near_point.xyz);
  ray.t_near = dot(near_point.xyz - ray.origin, ray.direction);
  ray.t_far = dot(far_point.xyz - ray.origin, ray.direction);
  return ray;
}

/* Distance along the ray to the opaque scene (meshes), from the depth texture. */
float scene_distance(Ray ray)
{
  float depth = texelFetch(scene_depth, ivec2(gl_FragCoord.xy), 0).r;
  if (depth >= 1.0) {
    return INFINITE_DISTANCE;
  }
  vec2 ndc = gl_FragCoord.xy / vec2(params.viewport_width, params.viewport_height) * 2.0 - 1.0;
  vec4 point = params.inverse_view_projection * vec4(ndc, depth * 2.0 - 1.0, 1.0);
  return dot(point.xyz / point.w - ray.origin, ray.direction);
}

vec3 object_point(Ray ray, float t)
{
  return (params.world_to_object * vec4(ray.origin + t * ray.direction, 1.0)).xyz;
}

/* [t_enter, t_exit] of the ray inside the box and the clip range; empty when t_enter >= t_exit. */
vec2 box_interval(Ray ray)
{
  vec3 origin = (params.world_to_object * vec4(ray.origin, 1.0)).xyz;
  vec3 direction = mat3(params.world_to_object) * ray.direction;
  vec3 inverse = 1.0 / direction; /* IEEE infinities handle axis-parallel rays */
  vec3 t0 = (params.box_min.xyz - origin) * inverse;
  vec3 t1 = (params.box_min.xyz + params.box_size.xyz - origin) * inverse;
  vec3 lo = min(t0, t1);
  vec3 hi = max(t0, t1);
  float t_enter = max(max(lo.x, lo.y), max(lo.z, ray.t_near));
  float t_exit = min(min(hi.x, hi.y), min(hi.z, ray.t_far));
  return vec2(t_enter, t_exit);
}

vec3 texture_coordinate(vec3 point)
{
  return (point - params.box_min.xyz) / params.box_size.xyz;
}


#if USES_SCALAR
float scalar_at(vec3 point)
{
  return texture(volume_texture, volume_axes(texture_coordinate(point))).r;
}
#else
float scalar_at(vec3 point)
{
  return 0.0; /* pre-classified DVR never needs the scalar itself */
}
#endif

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

/* Homogeneous segment of emission density `emission` and extinction `tau` over `length`. */
vec4 homogeneous_segment(vec3 emission, float tau, float length)
{
  float x = tau * length;
  float alpha = one_minus_exp(x);
  /* colour = emission / tau * alpha, written so tau -> 0 gives emission * length */
  float weight = (x > 1e-4) ? alpha / tau : length * (1.0 - 0.5 * x);
  return vec4(emission * weight, alpha);
}

#if CLASSIFICATION == PRE_INTEGRATED && MODE != MODE_ISOSURFACES
/* Table lookup at texel centres: x = back scalar, y = front scalar, layer = length index. */
vec4 table_fetch(float sf, float sb, float layer)
{
  float n = params.table_size;
  vec2 uv = (vec2(sb, sf) * (n - 1.0) + 0.5) / n;
  return texture(preintegration_table, vec3(uv, layer));
}

#  if SPLIT_SEGMENTS
/* Pre-integrated segment of any length, one fetch: the nearest table layer, rescaled to the
 * exact length by the partial-segment rule. The split ray caster looks up half segments in
 * a stack of half lengths, so inside the stack the length is within half a layer step
 * (render_plan.LAYER_STEP / 2 = 12.5 %) of a layer; the blend of two layers below would
 * double the table work for no visible gain (measured in docs/design.md §5), and a SIMD
 * GPU or llvmpipe pays for both sides of its branch. */
vec4 preintegrated_segment(float sf, float sb, float length)
{
  float layer = clamp(floor((length - params.table_first_length) / params.table_layer_spacing + 0.5),
                      0.0, params.table_layers - 1.0);
  float layer_length = params.table_first_length + layer * params.table_layer_spacing;
  return rescale_segment(table_fetch(sf, sb, layer), length / layer_length);
}
#  else
/* Pre-integrated segment of any length: the two table layers around `length`, each
 * rescaled to the exact length by the partial-segment rule, blended linearly. */
vec4 preintegrated_segment(float sf, float sb, float length)
{
  float layers = params.table_layers;
  float position = clamp((length - params.table_first_length) / params.table_layer_spacing, 0.0,
                         layers - 1.0);
  float lower = floor(position);
  float upper = min(lower + 1.0, layers - 1.0);
  float blend = position - lower;
  float lower_length = params.table_first_length + lower * params.table_layer_spacing;
  float upper_length = params.table_first_length + upper * params.table_layer_spacing;
  vec4 a = rescale_segment(table_fetch(sf, sb, lower), length / lower_length);
  if (blend <= 0.0) {
    return a;
  }
  vec4 b = rescale_segment(table_fetch(sf, sb, upper), length / upper_length);
  return mix(a, b, blend);
}
#  endif
#endif

#if CLASSIFICATION == POST_CLASSIFIED && MODE != MODE_ISOSURFACES
/* (emission.rgb, tau) of the transfer function at scalar s (post-classification). */
vec4 classify(float s)
{
  float n = float(textureSize(transfer_function, 0).x);
  return texture(transfer_function, vec2((s * (n - 1.0) + 0.5) / n, 0.5));
}
#endif

/* The DVR part of a segment from pf to pb (object space) with scalars sf, sb there and
 * `length` in world units. All classifications fetch the same two points; only where the TF
 * is applied differs. */
vec4 dvr_segment(vec3 pf, vec3 pb, float sf, float sb, float length)
{
#if MODE == MODE_ISOSURFACES
  return vec4(0.0);
#elif CLASSIFICATION == PRE_INTEGRATED
  return preintegrated_segment(sf, sb, length);
#else
#  if CLASSIFICATION == POST_CLASSIFIED
  vec4 front = classify(sf);
  vec4 back = classify(sb);
#  else /* PRE_CLASSIFIED: the TF was applied per voxel, the texture interpolates the result */
  vec4 front = texture(classified_volume, volume_axes(texture_coordinate(pf)));
  vec4 back = texture(classified_volume, volume_axes(texture_coordinate(pb)));
#  endif
  vec4 mean = 0.5 * (front + back);
  return homogeneous_segment(mean.rgb, mean.a, length);
#endif
}

#if USES_GRADIENT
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
#endif

/* A sample's world gradient, computed when a segment first needs it (six fetches): the ray
 * caster hands the back sample's to the next segment, and segments with no colour and no
 * surface never compute one. */
struct SampleGradient {
  vec3 value;
  bool known;
};

#if USES_GRADIENT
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
#endif

/* The whole segment: DVR (lit when shading is on) and, outside DVR mode, the first
 * isosurface the ray crosses in it (paper §5.3: one table lookup for any number of
 * surfaces), with the DVR split exactly around it. Premultiplied RGBA. `gf`, `gb`: the
 * gradients at pf and pb, filled in where they are computed. */
vec4 integrate_segment(Ray ray, vec3 pf, vec3 pb, float sf, float sb, float length,
                       inout SampleGradient gf, inout SampleGradient gb)
{
#if MODE == MODE_DVR
  vec4 segment = dvr_segment(pf, pb, sf, sb, length);
#  if SHADING
  segment = lit_segment(segment, ray, pf, pb, gf, gb);
#  endif
  return segment;
#else
  /* Nearest texel: a hit/miss decision must not be blended. Consecutive segments share
   * their sample, so the closed-front/open-back rule of the table hits a surface once. */
  float n = params.iso_table_size;
  ivec2 texel = ivec2(floor(vec2(sb, sf) * (n - 1.0) + 0.5));
  vec4 surface = texelFetch(iso_table, texel, 0);
  if (surface.a <= 0.0) {
    vec4 segment = dvr_segment(pf, pb, sf, sb, length);
#  if SHADING
    segment = lit_segment(segment, ray, pf, pb, gf, gb);
#  endif
    return segment;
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
  vec4 front = dvr_segment(pf, p_iso, sf, s_iso, weight * length);
  vec4 back = dvr_segment(p_iso, pb, s_iso, sb, (1.0 - weight) * length);
#    if SHADING
  vec3 gradient_iso = gradient_at(p_iso);
  front.rgb *= lighting_factor(0.5 * (gradient_front + gradient_iso), ray);
  back.rgb *= lighting_factor(0.5 * (gradient_iso + gradient_back), ray);
#    endif
  vec4 result = front + (1.0 - front.a) * lit;
  return result + (1.0 - result.a) * back;
#  else
  return lit;
#  endif
#endif
}

/* A tiny integer hash for per-pixel jitter that does not change between frames. */
float pixel_hash(vec2 pixel)
{
  uvec2 q = uvec2(pixel);
  uint h = q.x * 1664525u + q.y * 1013904223u;
  h ^= h >> 16u;
  h *= 2246822519u;
  h ^= h >> 13u;
  return float(h & 0x00FFFFFFu) / 16777216.0;
}
