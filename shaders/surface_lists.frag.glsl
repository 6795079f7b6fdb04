layout(early_fragment_tests) in;
/* The Gaussian surface's per-pixel lists (Bruckner 2019): every fragment of a point's sphere of
 * influence that the ray enters pushes an entry on its pixel's list. The strip's depth is the
 * sphere's nearest point and is tested early against the spheres drawn before (no depth
 * writes), so a point whose sphere of influence lies wholly behind them adds nothing.
 *
 * heads: per pixel the index of its last entry (0: none); counter: entries pushed this frame,
 * stored or not (so the renderer sees an overflow), and the longest list; counts: entries per
 * pixel. Entry i lives
 * at texel (i % NODE_WIDTH, i / NODE_WIDTH) of nodeLinks (next entry, ray parameter where the
 * ray enters the sphere of influence, kernel radius, RGBA8 colour) and nodeCentres (view-space
 * centre, sharpness). */

void main()
{
  vec3 origin, direction;
  view_ray(origin, direction);
  float enter, leave;
  if (!ray_sphere(origin, direction, vCentre, vRadius, enter, leave) || leave < 0.0) {
    discard; /* the ray misses the sphere of influence, or it lies behind the near plane */
  }
  enter = max(enter, 0.0);
  ivec2 pixel = ivec2(gl_FragCoord.xy);
  imageAtomicMax(counter, ivec2(1, 0), imageAtomicAdd(counts, pixel, 1u) + 1u);
  uint entry = imageAtomicAdd(counter, ivec2(0, 0), 1u) + 1u;
  if (entry > uint(uCapacity)) {
    discard; /* over capacity: counted, not stored; the renderer grows the storage */
  }
  uint next = imageAtomicExchange(heads, pixel, entry);
  ivec2 texel = ivec2(int(entry % uint(NODE_WIDTH)), int(entry / uint(NODE_WIDTH)));
  imageStore(nodeLinks, texel,
             uvec4(next, floatBitsToUint(enter), floatBitsToUint(vKernelRadius),
                   packUnorm4x8(vColor)));
  imageStore(nodeCentres, texel, vec4(vCentre, uSharpness));
  outScratch = vec4(1.0);
}
