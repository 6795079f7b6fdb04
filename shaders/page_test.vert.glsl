/* The page test of occlusion culling (molod_addon/core/occlusion.py): one point per page of
 * each record of a band, drawn into its texel of the flags target (uFlagsSize texels,
 * TABLE_WIDTH wide; record r's page k at r * FLAG_PAGES + k): 0 where the box around every
 * level of the page, placed by its copy and instance, lies behind the depth drawn by the
 * earlier bands over its whole screen rectangle (or wholly off the screen, or beyond the far
 * plane), else 1. Instance i is page i % uBlockPages of record uRecordOffset + i / uBlockPages
 * where the records may be blocks' (uBlockPages > 0, core/blocks.py; a page record has page 0
 * alone), else page 0 of record uRecordOffset + i. The impostor vertex stage then skips every
 * point of a page flagged 0. */

void main()
{
  int pages_per_record = max(uBlockPages, 1);
  int record = uRecordOffset + gpu_InstanceIndex / pages_per_record;
  int page_in_record = gpu_InstanceIndex % pages_per_record;
  vec4 place = table_texel(tRecords, record * RECORD_TEXELS);
  uvec4 ids = floatBitsToUint(table_texel(tRecords, record * RECORD_TEXELS + 1));
  int instance = int(ids.z);
  vec3 origin_view = place.xyz;
  if (is_block(ids.z)) { /* the page's place in its block */
    vec4 entry = table_texel(tBlocks, block_of(ids.z) * BLOCK_TEXELS + 2 + 2 * page_in_record);
    instance = int(floatBitsToUint(entry.w));
    origin_view += copy_rotation(tCopies, int(ids.y)) * entry.xyz;
  }
  if ((page_in_record > 0 && !is_block(ids.z)) || uint(instance) == 0xFFFFFFFFu) {
    gl_Position = vec4(2.0, 2.0, 2.0, 1.0); /* no such page: nothing to flag */
    gl_PointSize = 1.0;
    vFlag = 1.0;
    return;
  }
  int stored = int(ids.w) * STORED_TEXELS;
  vec3 origin = table_texel(tStored, stored).xyz;
  vec3 low = table_texel(tStored, stored + 1).xyz - origin;
  vec3 high = table_texel(tStored, stored + 2).xyz - origin;
  mat3 rotation = placement(tCopies, tInstances, int(ids.y), instance);
  mat4 p = frame.projection;
  vec2 size = frame.viewport.zw;
  vec4 rect = vec4(1e30, 1e30, -1e30, -1e30);
  float near_depth = 1e30;
  bool testable = true;
  for (int k = 0; k < 8; k++) {
    vec3 corner = vec3((k & 1) != 0 ? high.x : low.x, (k & 2) != 0 ? high.y : low.y,
                       (k & 4) != 0 ? high.z : low.z);
    vec3 v = rotation * corner + origin_view;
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
  int flag = record * FLAG_PAGES + page_in_record;
  ivec2 texel = ivec2(flag % TABLE_WIDTH, flag / TABLE_WIDTH);
  gl_Position = vec4((vec2(texel) + 0.5) / vec2(uFlagsSize) * 2.0 - 1.0, 0.0, 1.0);
  gl_PointSize = 1.0;
}
