/* Sphere impostors. One instanced 4-vertex strip per point; the point, its parent in the next
 * coarser level and both colours are fetched from textures. Blending (thesis 4.2): children
 * migrate to their parent and shrink to nothing, the heir grows to the parent's radius.
 *
 * One draw places every copy of a page held at one level: instance i draws point i % uCount
 * of record uRecordOffset + i / uCount (core/frame.py draw_records: the copy's rotation and
 * scale, its origin in view, its blend, and the index of its first point).
 *
 * A point whose colour has alpha 0 (a hidden chain) is not drawn.
 *
 * With occlusion culling the instances are the points of a list of blocks (tBlocks: block id
 * and record of each entry from uBlockOffset on, BLOCK_POINTS points each) instead of every
 * point of the records' pages.
 *
 * The strip covers the exact screen-space bounds of the perspective-projected sphere
 * (M. Mara, M. McGuire, "2D Polyhedral Bounds of a Clipped, Perspective-Projected 3D Sphere",
 * JCGT 2013), so the fragment shader can trace the true sphere. */

ivec2 texel_of(int index)
{
  return ivec2(index % uTexWidth, index / uTexWidth);
}

vec4 record_texel(int record, int k)
{
  int index = record * RECORD_TEXELS + k;
  return texelFetch(tRecords, ivec2(index % RECORD_TEXTURE_WIDTH, index / RECORD_TEXTURE_WIDTH),
                    0);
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

void main()
{
  int instance = gpu_InstanceIndex;
  int record, index;
  if (uUseBlocks != 0) {
    int entry = uBlockOffset + instance / BLOCK_POINTS;
    ivec2 texel = ivec2(entry % BLOCK_TEXTURE_WIDTH, entry / BLOCK_TEXTURE_WIDTH);
    vec2 listed = texelFetch(tBlocks, texel, 0).rg;
    index = int(floatBitsToUint(listed.r)) * BLOCK_POINTS + instance % BLOCK_POINTS;
    record = int(floatBitsToUint(listed.g));
    if (index >= uCount) { /* past the end of the page's last, partial block */
      gl_Position = vec4(2.0, 2.0, 2.0, 1.0);
      return;
    }
  }
  else {
    record = uRecordOffset + instance / uCount;
    index = instance % uCount;
  }
  vec4 place = record_texel(record, 3);
  vec4 origin = record_texel(record, 4);
  index += int(floatBitsToUint(origin.w));
  vec4 point = texelFetch(tPoints, texel_of(index), 0);
  uint bits = floatBitsToUint(point.w);
  int parent_index = int((bits >> 16) & 0x7FFFu);
  bool heir = (bits >> 31) == 1u;
  vec4 parent = texelFetch(tParents, texel_of(parent_index), 0);
  float radius = decode_radius(bits & 0xFFFFu);
  float parent_radius = decode_radius(floatBitsToUint(parent.w) & 0xFFFFu);

  /* Positions relative to the page's origin (a float32 difference of nearby values, exact),
   * turned to view space by the copy's rotation and scale plus the origin's view position,
   * which the CPU works out in float64: no float32 sum of large terms, so a structure 10^6 A
   * from the origin or the camera draws as it does at the origin. */
  mat3 rotation = mat3(record_texel(record, 0).xyz, record_texel(record, 1).xyz,
                       record_texel(record, 2).xyz);
  vec3 local = point.xyz - origin.xyz;
  vec3 parent_local = parent.xyz - origin.xyz;

  float blend = place.w;
  if (uBlendByDistance == 1) {
    float distance = length(rotation * local + place.xyz) / uScale;
    vec2 band = frame.distance_band;
    blend = clamp(clamp((distance - band.x) / band.y, 0.0, 1.0) - frame.level_offset, 0.0, 1.0);
  }
  vec3 centre = mix(local, parent_local, blend);
  float r = (heir ? mix(radius, parent_radius, blend) : radius * (1.0 - blend)) * uScale;
#ifdef SURFACE_LISTS
  /* the surface's lists: the point's kernel, drawn as its sphere of influence */
  vKernelRadius = r;
  r *= uInfluenceScale;
#endif
  vColor = mix(decode_colour(texelFetch(tColors, texel_of(index), 0)),
               decode_colour(texelFetch(tParentColors, texel_of(parent_index), 0)), blend);
  if (vColor.a < 0.5) {
    /* a hidden chain (alpha 0, core/dataset.py): neither a sphere nor a surface entry; a
     * blending point shows while most of the blend is of a shown one */
    gl_Position = vec4(2.0, 2.0, 2.0, 1.0);
    return;
  }
  /* the copy's shade (core/palette.py copy_tint): copies side by side differ */
  vColor = vec4(vColor.rgb * uTint, 1.0);

  vec3 c = rotation * centre + place.xyz;
  vCentre = c;
  vRadius = r;
  mat4 p = frame.projection;
  vec2 corner = aCorner * 0.5 + 0.5; /* 0 or 1 per axis */
  vec3 ndc;
  if (p[3][3] == 0.0) { /* perspective */
    float depth = -c.z;
    float near = p[3][2] / (p[2][2] - 1.0); /* the near plane's depth */
    if (r <= 0.0 || dot(c, c) <= r * r || depth + r <= near) {
      /* vanished, the camera is inside the sphere, or it lies wholly before the near plane */
      gl_Position = vec4(2.0, 2.0, 2.0, 1.0);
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
    }
    bx = clamp(bx * p[0][0] - p[2][0], -2.0, 2.0);
    by = clamp(by * p[1][1] - p[2][1], -2.0, 2.0);
    ndc.xy = vec2(mix(bx.x, bx.y, corner.x), mix(by.x, by.y, corner.y));
  }
  else { /* orthographic */
    vec4 centre_clip = p * vec4(c, 1.0);
    vec2 extent = vec2(p[0][0], p[1][1]) * r;
    ndc.xy = centre_clip.xy + (corner * 2.0 - 1.0) * extent;
    ndc.z = (p * vec4(c.xy, c.z + r, 1.0)).z;
  }
  /* keep the strip between the clip planes: the fragment shader writes the true depth */
  gl_Position = vec4(ndc.xy, clamp(ndc.z, -0.999999, 0.999999), 1.0);
}
