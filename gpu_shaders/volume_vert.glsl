/* SPDX-License-Identifier: GPL-3.0-or-later */
/* A screen-space rectangle bounding the volume's projection: every pixel whose ray may hit the
 * box runs the fragment shader once per draw (slab techniques draw one instance per slab,
 * farthest first, so over-blending composites back to front; slab_base offsets the index when
 * interleaved stacks draw one slab at a time). */
void main()
{
  slab_index = gl_InstanceID + slab_base;
  gl_Position = vec4(position, 0.0, 1.0);
}
