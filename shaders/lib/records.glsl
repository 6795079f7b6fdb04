/* What the vertex stages read of a drawn entry (molod_addon/core/frame.py frame_draws): its
 * record (RECORD_TEXELS texels: the view position of its page's origin and its blend; the bits
 * of its first point, copy, instance and stored page), its copy's model-view rotation and scale
 * (COPY_TEXELS), its instance's rotation (INSTANCE_TEXELS) and its stored page's origin and box
 * (STORED_TEXELS). Each table is a texture TABLE_WIDTH texels wide, read with texelFetch. */

vec4 table_texel(sampler2D table, int index)
{
  return texelFetch(table, ivec2(index % TABLE_WIDTH, index / TABLE_WIDTH), 0);
}

/* The rotation (and scale, view units per A) that takes a point of `copy`'s `instance` from its
 * prototype's coordinates to view space: the copy's model-view after the instance's transform. */
mat3 placement(sampler2D copies, sampler2D instances, int copy, int instance)
{
  int c = copy * COPY_TEXELS, i = instance * INSTANCE_TEXELS;
  mat3 view = mat3(table_texel(copies, c).xyz, table_texel(copies, c + 1).xyz,
                   table_texel(copies, c + 2).xyz);
  mat3 placed = mat3(table_texel(instances, i).xyz, table_texel(instances, i + 1).xyz,
                     table_texel(instances, i + 2).xyz);
  return view * placed;
}
