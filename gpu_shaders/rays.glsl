/* SPDX-License-Identifier: GPL-3.0-or-later */
/* Rays through pixels, the box, the opaque scene's depth, the scalar at a point and the
 * cache of a sample's gradient (FRAME, gpu_shaders/features/frame.py).
 * Requires: volume_axes.glsl.
 * Reads: USES_SCALAR. */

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

/* A sample's world gradient, computed when a segment first needs it (six fetches,
 * lighting.glsl): the ray caster hands the back sample's to the next segment, and segments
 * with no colour and no surface never compute one. */
struct SampleGradient {
  vec3 value;
  bool known;
};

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
