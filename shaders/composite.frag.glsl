/* Copies the renderer's colour into the caller's framebuffer with its depth, so that the
 * molecules depth-test against what the caller has drawn; empty pixels are left alone. A
 * pixel with colour but no depth (the blurred rim that depth of field spreads beyond a
 * silhouette) lies behind everything: it shows only where the caller drew nothing.
 * The colour is linear and premultiplied. Blender shows what add-ons draw into a 3D view
 * through a 2.2 power, so for that target the sRGB encoding of the colour is written raised
 * to 2.2: the screen then shows the colour a render shows. */

void main()
{
  vec4 colour = texture(tColor, vUv);
  if (colour.a <= 0.0) {
    discard;
  }
  float depth = texture(tDepth, vUv).r;
  if (uOverlayTarget != 0) {
    vec3 encoded = srgb_encode(clamp(colour.rgb / colour.a, 0.0, 1.0));
    colour.rgb = pow(encoded, vec3(2.2)) * colour.a;
  }
  outColor = colour;
  gl_FragDepth = depth;
}
