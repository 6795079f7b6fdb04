/* Sphere impostors. One instanced 4-vertex strip per point, or with uSprites one point sprite
 * per point drawn without instances (i below is then the vertex: core/sprites.py says where
 * a sprite draws what the strip would); the point, its parent in the next coarser level and
 * both colours are fetched from textures. Blending (thesis 4.2): children
 * migrate to their parent and shrink to nothing, the heir grows to the parent's radius.
 *
 * One draw places every entry of a run (core/frame.py frame_draws: the copies of a stored page
 * held at one level, of every copy of a data set): instance i draws the point at place
 * uSlice * uCount + i % uCount of record uRecordOffset + i / uCount (lib/records.glsl: its
 * origin's view position, its blend, its first point, copy, instance and stored page); in a
 * run of blocks' records (uBlockPages > 0, core/blocks.py), of page (i / uCount) % uBlockPages
 * of the block of record uRecordOffset + i / (uCount * uBlockPages); where
 * uCount is the points of a slice: with uOrdered, the place is in the page's order along the
 * axis nearest the copy's viewing direction (tOrder, front first: core/occlusion.py
 * axis_orders), so that slice 0 holds the page's front part; else it is the point itself.
 *
 * A point whose colour has alpha 0 (a hidden chain) is not drawn.
 *
 * Occlusion culling (core/occlusion.py), with uCull: a point whose page's box the page test of
 * this band found hidden (tFlags, a texel per page of a record, with uTestPages), whose
 * sphere lies behind the depth drawn by the earlier bands over its whole rectangle
 * (tPyramid0..2, with uTestPoints), wholly off the screen or beyond the far plane is not
 * drawn, and counted per copy and level in counters
 * (COUNTER_LANES lanes each, summed by the renderer).
 *
 * The strip covers the exact screen-space bounds of the perspective-projected sphere
 * (M. Mara, M. McGuire, "2D Polyhedral Bounds of a Clipped, Perspective-Projected 3D Sphere",
 * JCGT 2013), and the sprite a square around them, so the fragment shader can trace the true
 * sphere. */

ivec2 texel_of(int index)
{
  return ivec2(index % uTexWidth, index / uTexWidth);
}

/* Bounds of x / depth over a sphere at (centre_axis, depth) of radius r, depth > r. */
vec2 tangent_bounds(float centre_axis, float depth, float r)
{
  float root = sqrt(max(centre_axis * centre_axis + depth * depth - r * r, 0.0));
  float denominator = depth * depth - r * r;
  return vec2(centre_axis * depth - r * root, centre_axis * depth + r * root) / denominator;
}

/* Bounds of x / depth over the part beyond depth `near` of a sphere at centre_axis of radius r
 * whose far side lies at depth `far` (> near): the box of its x range between the two depths
 * holds that part, and x / depth is extreme at the box's corners. */
vec2 box_bounds(float centre_axis, float near, float far, float r)
{
  vec2 low = vec2(centre_axis - r) / vec2(near, far);
  vec2 high = vec2(centre_axis + r) / vec2(near, far);
  return vec2(min(low.x, low.y), max(high.x, high.y));
}

/* The point this vertex is of: its instance's, or a sprite's own (uSprites: one vertex a
 * point, drawn without instances). */
int point_index()
{
  return uSprites != 0 ? gl_VertexID : gpu_InstanceIndex;
}

/* Not drawn: outside the clip volume. */
void skip()
{
  gl_Position = vec4(2.0, 2.0, 2.0, 1.0);
  gl_PointSize = 1.0;
}

/* Not drawn, as hidden: counted for copy `copy` (once per point, by its first vertex). */
void cull(int copy)
{
  if (uSprites != 0 || gl_VertexID == 0) {
    int counter = ((uCounterOffset + copy * uLevels + uLevel) * COUNTER_LANES
                   + (point_index() & (COUNTER_LANES - 1)));
    imageAtomicAdd(counters, ivec2(counter % TABLE_WIDTH, counter / TABLE_WIDTH), 1u);
  }
  skip();
}

void main()
{
  int instance = point_index();
  int pages_per_record = max(uBlockPages, 1);
  int record = uRecordOffset + instance / (uCount * pages_per_record);
  int place_in_order = uSlice * uCount + instance % uCount;
  if (place_in_order >= uPoints) {
    skip(); /* past the page's last point, in its last slice */
    return;
  }
  uvec4 ids = floatBitsToUint(table_texel(tRecords, record * RECORD_TEXELS + 1));
  int copy = int(ids.y);
  int page_in_record = (instance / uCount) % pages_per_record;
  vec4 place = table_texel(tRecords, record * RECORD_TEXELS);
  vec3 origin_view = place.xyz;
  int first = int(ids.x);
  int page_instance = int(ids.z);
  if (uBlockPages > 0) {
    /* a block's record: this point's page is place (i / uCount) % uBlockPages of the
     * block, placed by its instance at its offset from the block's reference (a small
     * float32 vector, turned by the copy) */
    int at = block_of(ids.z) * BLOCK_TEXELS + 2 + 2 * page_in_record;
    vec4 entry = table_texel(tBlocks, at);
    uint entry_instance = floatBitsToUint(entry.w);
    if (entry_instance == 0xFFFFFFFFu) {
      skip(); /* past the block's last page (no flag of its own) */
      return;
    }
    page_instance = int(entry_instance);
    origin_view += copy_rotation(tCopies, copy) * entry.xyz;
    if (uOverview != 0) {
      first = int(floatBitsToUint(table_texel(tBlocks, at + 1).x)); /* the overview's page */
    }
  }
  if (uTestPages != 0 && table_texel(tFlags, record * FLAG_PAGES + page_in_record).r < 0.5) {
    cull(copy); /* its page's box lies behind what the earlier bands drew */
    return;
  }
  vec3 origin = table_texel(tStored, int(ids.w) * STORED_TEXELS).xyz;
  float scale = table_texel(tCopies, copy * COPY_TEXELS).w; /* view units per A */
  mat3 rotation = placement(tCopies, tInstances, copy, page_instance);
  int index = place_in_order;
  if (uOrdered != 0) {
    /* view depth grows along `towards` in the prototype's coordinates: the page's order along
     * the axis nearest it, ascending where the axis points away from the camera */
    vec3 towards = -vec3(rotation[0][2], rotation[1][2], rotation[2][2]);
    vec3 size = abs(towards);
    int axis = size.x >= size.y ? (size.x >= size.z ? 0 : 2) : (size.y >= size.z ? 1 : 2);
    int at = axis * uPoints + (towards[axis] >= 0.0 ? place_in_order
                                                     : uPoints - 1 - place_in_order);
    uint pair = floatBitsToUint(texelFetch(tOrder, texel_of(at / 2), 0).r); /* 16 bits each */
    index = int((at % 2 == 0 ? pair : pair >> 16) & 0xFFFFu);
  }
  index += first;
  vec4 point = texelFetch(tPoints, texel_of(index), 0);
  uint bits = floatBitsToUint(point.w);
  int parent_index = int((bits >> 16) & 0x7FFFu);
  bool heir = (bits >> 31) == 1u;
  vec4 parent = texelFetch(tParents, texel_of(parent_index), 0);
  float radius = decode_radius(bits & 0xFFFFu);
  float parent_radius = decode_radius(floatBitsToUint(parent.w) & 0xFFFFu);

  /* Positions relative to the page's origin (a float32 difference of nearby values, exact),
   * turned to view space by the copy's and the instance's rotation and scale plus the
   * origin's view position, which the CPU works out in float64: no float32 sum of large
   * terms, so a structure 10^6 A from the origin or the camera draws as it does at the
   * origin. */
  vec3 local = point.xyz - origin;
  vec3 parent_local = parent.xyz - origin;

  float blend = place.w;
  if (uBlendByDistance == 1) {
    float distance = length(rotation * local + origin_view) / scale;
    vec2 band = frame.distance_band;
    blend = clamp(clamp((distance - band.x) / band.y, 0.0, 1.0) - frame.level_offset, 0.0, 1.0);
  }
  vec3 centre = mix(local, parent_local, blend);
  /* the other children keep their size as they move in (at most the parent's by the end,
   * where the heir's sphere hides them): shrinking them to nothing left holes midway, a blend
   * of 0.5 drew a picture farther from the converged one than either level (docs/benchmarks.md,
   * "Coarse levels where Auto draws them") */
  float r = (heir ? mix(radius, parent_radius, blend)
                  : mix(radius, min(radius, parent_radius), blend)) * scale;
  /* the atoms this sphere stands for, for the light of what a pixel covers of them
   * (shade_footprint): an atom is its own sphere, a coarse point's are ATOM_RADIUS A */
  vAtomRadius = min(r, ATOM_RADIUS * scale);
#ifdef SURFACE_LISTS
  /* the surface's lists: the point's kernel, drawn as its sphere of influence */
  vKernelRadius = r;
  r *= uInfluenceScale;
#endif
  vec3 c = rotation * centre + origin_view;
  vCentre = c;
  vRadius = r;
  mat4 p = frame.projection;
  vec2 corner = aCorner * 0.5 + 0.5; /* 0 or 1 per axis */
  vec3 ndc;
  vec4 bounds; /* of the strip in ndc: x0, y0, x1, y1 */
  bool testable = true; /* the strip's depth is the sphere's nearest */
  if (p[3][3] == 0.0) { /* perspective */
    float depth = -c.z;
    float near = p[3][2] / (p[2][2] - 1.0); /* the near plane's depth */
    if (r <= 0.0 || dot(c, c) <= r * r || depth + r <= near) {
      /* vanished, the camera is inside the sphere, or it lies wholly before the near plane */
      skip();
      return;
    }
    vec2 bx, by;
    if (depth > r * 1.0001) {
      bx = tangent_bounds(c.x, depth, r);
      by = tangent_bounds(c.y, depth, r);
      vec4 front = p * vec4(c.xy, c.z + r, 1.0);
      ndc.z = front.z / max(front.w, 1e-20);
    }
    else {
      /* the sphere reaches behind the camera (the camera is between atoms): a rectangle
       * around its part beyond the near plane, kept near the screen, at the near plane */
      bx = box_bounds(c.x, near, depth + r, r);
      by = box_bounds(c.y, near, depth + r, r);
      ndc.z = -1.0;
      testable = false;
    }
    bx = clamp(bx * p[0][0] - p[2][0], -2.0, 2.0);
    by = clamp(by * p[1][1] - p[2][1], -2.0, 2.0);
    bounds = vec4(bx.x, by.x, bx.y, by.y);
  }
  else { /* orthographic */
    vec4 centre_clip = p * vec4(c, 1.0);
    vec2 extent = vec2(p[0][0], p[1][1]) * r;
    bounds = vec4(centre_clip.xy - extent, centre_clip.xy + extent);
    ndc.z = (p * vec4(c.xy, c.z + r, 1.0)).z;
  }
  ndc.xy = mix(bounds.xy, bounds.zw, corner);
  if (uCull != 0) {
    vec2 size = frame.viewport.zw;
    vec4 rect = (bounds + 1.0) * 0.5 * vec4(size, size); /* pixels */
    float near_depth = ndc.z * 0.5 + 0.5;
    if (off_screen(rect, size) || (testable && near_depth > 1.0) ||
        (uTestPoints != 0 && testable &&
         pyramid_hidden(tPyramid0, tPyramid1, tPyramid2, rect, near_depth, POINT_SPAN)))
    {
      cull(copy);
      return;
    }
  }
  /* the colour, once the point is known to be drawn */
  /* a slot holds the colours of each class of copies one after the other (core/frame.py
   * page_colours): this copy's instance says which (the overview's are by page) */
  int colour_class = uOverview != 0 ? 0 : int(floatBitsToUint(
      table_texel(tInstances, page_instance * INSTANCE_TEXELS).w));
  vColor = mix(decode_colour(texelFetch(tColors, texel_of(colour_class * uPoints + index), 0)),
               decode_colour(texelFetch(tParentColors,
                                        texel_of(colour_class * uParentPoints + parent_index),
                                        0)), blend);
  if (vColor.a < 0.5) {
    /* a hidden chain (alpha 0, core/dataset.py): neither a sphere nor a surface entry; a
     * blending point shows while most of the blend is of a shown one */
    skip();
    return;
  }
  /* the copy's shade (core/palette.py copy_tint, packed in its copy's second texel by
   * core/frame.py frame_draws): copies side by side differ */
  vec3 tint = unpackUnorm4x8(floatBitsToUint(table_texel(tCopies, copy * COPY_TEXELS + 1).w)).rgb;
  vColor = vec4(vColor.rgb * tint, 1.0);
  /* keep the strip between the clip planes: the fragment shader writes the true depth */
  gl_Position = vec4(ndc.xy, clamp(ndc.z, -0.999999, 0.999999), 1.0);
  if (uSprites != 0) {
    /* a square around the rectangle's part on the screen, a pixel wider: its centre lies on
     * the screen, where a point is not clipped (core/sprites.py keeps it within
     * SPRITE_PIXELS) */
    vec4 shown = vec4(max(bounds.xy, vec2(-1.0)), min(bounds.zw, vec2(1.0)));
    if (any(greaterThanEqual(shown.xy, shown.zw))) {
      skip(); /* (as the strip would be clipped) */
      return;
    }
    vec2 extent = (shown.zw - shown.xy) * 0.5 * frame.viewport.zw;
    gl_PointSize = max(extent.x, extent.y) + 1.0;
    gl_Position.xy = (shown.xy + shown.zw) * 0.5;
  }
}
