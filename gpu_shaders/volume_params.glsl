/* Uniform block shared by every volume shader (std140: only mat4 and vec4 members, so the
 * Python side packs plain float32 arrays). Lengths are world units along the view ray. */
struct VolumeParams {
  mat4 inverse_view_projection; /* clip -> world, for per-pixel rays and scene depth */
  mat4 world_to_object;
  vec4 camera_position;  /* xyz world eye; w = 1 perspective, 0 orthographic */
  vec4 box_min;          /* object space, xyz */
  vec4 box_size;         /* object space, xyz */
  vec4 viewport;         /* xy target size in pixels; z early-termination alpha; w max segments */
  vec4 segment;          /* x nominal segment length d; y jitter on (1/0); z table layer count */
  vec4 table_lengths;    /* x first layer length; y layer spacing; z table size N */
  vec4 slab_plane;       /* object-space plane function q(p) = dot(xyz, p) + w, |grad q| = 1 world */
  vec4 slab_range;       /* x q of the farthest slab's front plane; y slab spacing (q units) */
  vec4 lighting;         /* ambient, diffuse, specular, shininess */
  vec4 light;            /* xyz world direction toward the light; w = 1 headlight */
  vec4 flags;            /* x two-sided; y iso table size */
};
