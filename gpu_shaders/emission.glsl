/* SPDX-License-Identifier: GPL-3.0-or-later */
/* The emission field (EMISSION_FIELD, gpu_shaders/features/emission.py): a pure emitter
 * with its own scalar texture and table stack; its segment from pf to pb (object space),
 * its scalar fetched at the two ends (the split ray caster calls this per half).
 * Requires: rays.glsl, table_stack.glsl. */

float emission_scalar_at(vec3 point)
{
  return texture(emission_volume, volume_axes(texture_coordinate(point))).r;
}

vec4 emission_segment(vec3 pf, vec3 pb, float length)
{
  return stack_segment(emission_table, params.emission_stack, emission_scalar_at(pf),
                       emission_scalar_at(pb), length);
}
