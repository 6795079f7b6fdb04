/* The page test of occlusion culling (molod_addon/core/occlusion.py): one point per record of a
 * band (uRecordOffset + gpu_InstanceIndex), drawn into its texel of the flags target (uFlagsSize
 * texels, TABLE_WIDTH wide): 0 where the box around every level of its page, placed by its
 * copy and instance (or the box around a block's pages, placed by its copy), lies behind the depth drawn by the earlier bands over its whole screen
 * rectangle (or wholly off the screen, or beyond the far plane), else 1. The impostor vertex
 * stage then skips every point of a page flagged 0. */

void main()
{
  int record = uRecordOffset + gpu_InstanceIndex;
  vec4 place = table_texel(tRecords, record * RECORD_TEXELS);
  uvec4 ids = floatBitsToUint(table_texel(tRecords, record * RECORD_TEXELS + 1));
  vec3 low, high;
  mat3 rotation;
  if (is_block(ids.z)) { /* the box around the block's pages, relative to its reference */
    int at = block_of(ids.z) * BLOCK_TEXELS;
    low = table_texel(tBlocks, at).xyz;
    high = table_texel(tBlocks, at + 1).xyz;
    rotation = copy_rotation(tCopies, int(ids.y));
  }
  else {
    int stored = int(ids.w) * STORED_TEXELS;
    vec3 origin = table_texel(tStored, stored).xyz;
    low = table_texel(tStored, stored + 1).xyz - origin;
    high = table_texel(tStored, stored + 2).xyz - origin;
    rotation = placement(tCopies, tInstances, int(ids.y), int(ids.z));
  }
  mat4 p = frame.projection;
  vec2 size = frame.viewport.zw;
  vec4 rect = vec4(1e30, 1e30, -1e30, -1e30);
  float near_depth = 1e30;
  bool testable = true;
  for (int k = 0; k < 8; k++) {
    vec3 corner = vec3((k & 1) != 0 ? high.x : low.x, (k & 2) != 0 ? high.y : low.y,
                       (k & 4) != 0 ? high.z : low.z);
    vec3 v = rotation * corner + place.xyz;
    vec4 clip = p * vec4(v, 1.0);
    if (clip.w <= 0.0 || clip.z < -clip.w) {
      testable = false; /* the box reaches the near plane: drawn untested */
      break;
    }
    vec3 ndc = clip.xyz / clip.w;
    rect = vec4(min(rect.xy, ndc.xy), max(rect.zw, ndc.xy));
    near_depth = min(near_depth, ndc.z * 0.5 + 0.5);
  }
  rect = (rect + 1.0) * 0.5 * vec4(size, size);
  bool hidden = testable && (off_screen(rect, size) || near_depth > 1.0 ||
                             pyramid_hidden(tPyramid0, tPyramid1, tPyramid2, rect, near_depth, PAGE_SPAN));
  vFlag = hidden ? 0.0 : 1.0;
  ivec2 texel = ivec2(record % TABLE_WIDTH, record / TABLE_WIDTH);
  gl_Position = vec4((vec2(texel) + 0.5) / vec2(uFlagsSize) * 2.0 - 1.0, 0.0, 1.0);
  gl_PointSize = 1.0;
}
