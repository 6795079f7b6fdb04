/* One texel of the coarse maximum-depth image that occlusion culling tests blocks against
 * (molod_addon/core/occlusion.py): the farthest depth of the DEPTH_TEXEL x DEPTH_TEXEL pixels it
 * covers. */

void main()
{
  ivec2 size = textureSize(tDepth, 0);
  ivec2 base = ivec2(gl_FragCoord.xy) * DEPTH_TEXEL;
  float farthest = 0.0;
  for (int y = 0; y < DEPTH_TEXEL; y++) {
    for (int x = 0; x < DEPTH_TEXEL; x++) {
      ivec2 pixel = min(base + ivec2(x, y), size - 1);
      farthest = max(farthest, texelFetch(tDepth, pixel, 0).r);
    }
  }
  outDepth = vec4(farthest, 0.0, 0.0, 1.0);
}
