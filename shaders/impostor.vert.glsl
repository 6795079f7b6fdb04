/* Sphere impostors. One instanced 4-vertex strip per point; the point, its parent in the next
 * coarser level and both colours are fetched from textures. Blending (thesis 4.2): children
 * migrate to their parent and shrink to nothing, the heir grows to the parent's radius.
 *
 * A point whose colour has alpha 0 (a hidden chain) is not drawn.
 *
 * With occlusion culling the instances are the points of a list of blocks (tBlocks, block ids
 * from uBlockOffset on, BLOCK_POINTS points each) instead of all points of the page.
 *
 * The strip covers the exact screen-space bounds of the perspective-projected sphere
 * (M. Mara, M. McGuire, "2D Polyhedral Bounds of a Clipped, Perspective-Projected 3D Sphere",
 * JCGT 2013), so the fragment shader can trace the true sphere. */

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

void main()
{
  int index = gpu_InstanceIndex;
  if (uUseBlocks != 0) {
    int entry = uBlockOffset + index / BLOCK_POINTS;
    ivec2 texel = ivec2(entry % BLOCK_TEXTURE_WIDTH, entry / BLOCK_TEXTURE_WIDTH);
    int block = int(floatBitsToUint(texelFetch(tBlocks, texel, 0).r));
    index = block * BLOCK_POINTS + index % BLOCK_POINTS;
    if (index >= uCount) { /* past the end of the page's last, partial block */
      gl_Position = vec4(2.0, 2.0, 2.0, 1.0);
      return;
    }
  }
  vec4 point = texelFetch(tPoints, texel_of(index), 0);
  uint bits = floatBitsToUint(point.w);
  int parent_index = int((bits >> 16) & 0x7FFFu);
  bool heir = (bits >> 31) == 1u;
  vec4 parent = texelFetch(tParents, texel_of(parent_index), 0);
  float radius = decode_radius(bits & 0xFFFFu);
  float parent_radius = decode_radius(floatBitsToUint(parent.w) & 0xFFFFu);

  /* Positions relative to the page's origin uOrigin (a float32 difference of nearby values,
   * exact), turned to view space by the model-view's rotation and scale plus the origin's view
   * position uOriginView, which the CPU works out in float64: no float32 sum of large terms,
   * so a structure 10^6 A from the origin or the camera draws as it does at the origin. */
  mat3 rotation = mat3(frame.model_view);
  vec3 local = point.xyz - uOrigin;
  vec3 parent_local = parent.xyz - uOrigin;

  float blend = uBlend;
  if (uBlendByDistance == 1) {
    float distance = length(rotation * local + uOriginView) / uScale;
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
  vColor.a = 1.0;

  vec3 c = rotation * centre + uOriginView;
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
