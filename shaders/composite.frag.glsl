/* Copies the renderer's colour into the caller's framebuffer with its depth, so that the
 * molecules depth-test against what the caller has drawn; empty pixels are left alone. */

void main()
{
  float depth = texture(tDepth, vUv).r;
  if (depth >= 1.0) {
    discard;
  }
  outColor = texture(tColor, vUv);
  gl_FragDepth = depth;
}
