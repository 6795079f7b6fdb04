/* What the vertex stages read of a drawn entry (molod_addon/core/frame.py frame_draws): its
 * record (RECORD_TEXELS texels: the view position of its page's origin, or of its block's
 * reference, and its blend; the bits of its first point, copy, instance or block and stored
 * page), its copy's model-view rotation and scale (COPY_TEXELS), its instance's rotation
 * (INSTANCE_TEXELS), its stored page's origin and box (STORED_TEXELS) and a block's box and
 * pages (BLOCK_TEXELS, core/blocks.py block_texels). Each table is a texture TABLE_WIDTH
 * texels wide, read with texelFetch. */

vec4 table_texel(sampler2D table, int index)
{
  return texelFetch(table, ivec2(index % TABLE_WIDTH, index / TABLE_WIDTH), 0);
}

/* The rotation (and scale, view units per A) that takes a point of `copy`'s `instance` from its
 * prototype's coordinates to view space: the copy's model-view after the instance's transform. */
mat3 copy_rotation(sampler2D copies, int copy)
{
  int c = copy * COPY_TEXELS;
  return mat3(table_texel(copies, c).xyz, table_texel(copies, c + 1).xyz,
              table_texel(copies, c + 2).xyz);
}

/* Whether a record's instance field holds a block (core/blocks.py: its pages are walked by
 * the vertex stage, their places in tBlocks, BLOCK_TEXELS texels a block), and which. */
bool is_block(uint instance_field)
{
  return (instance_field & 0x80000000u) != 0u;
}

int block_of(uint instance_field)
{
  return int(instance_field & 0x7FFFFFFFu);
}

mat3 placement(sampler2D copies, sampler2D instances, int copy, int instance)
{
  int i = instance * INSTANCE_TEXELS;
  mat3 view = copy_rotation(copies, copy);
  mat3 placed = mat3(table_texel(instances, i).xyz, table_texel(instances, i + 1).xyz,
                     table_texel(instances, i + 2).xyz);
  return view * placed;
}
