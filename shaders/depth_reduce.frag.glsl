/* One texel of a level of the maximum-depth pyramid that occlusion culling tests against
 * (molod_addon/core/occlusion.py): the farthest depth of the uFactor x uFactor texels of
 * tDepth it covers (the depth target's pixels, or the finer level's texels). */

void main()
{
  ivec2 size = textureSize(tDepth, 0);
  ivec2 base = ivec2(gl_FragCoord.xy) * uFactor;
  float farthest = 0.0;
  for (int y = 0; y < uFactor; y++) {
    for (int x = 0; x < uFactor; x++) {
      ivec2 texel = min(base + ivec2(x, y), size - 1);
      farthest = max(farthest, texelFetch(tDepth, texel, 0).r);
    }
  }
  outDepth = vec4(farthest, 0.0, 0.0, 1.0);
}
