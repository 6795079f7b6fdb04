/* Copies the renderer's colour into the caller's framebuffer with its depth, so that the
 * molecules depth-test against what the caller has drawn; empty pixels are left alone.
 * The colour is linear and premultiplied; a display-referred target (Blender's 3D view
 * where add-ons draw) gets it sRGB-encoded. */

vec3 srgb_encode(vec3 linear)
{
  vec3 low = linear * 12.92;
  vec3 high = 1.055 * pow(linear, vec3(1.0 / 2.4)) - 0.055;
  return mix(high, low, vec3(lessThanEqual(linear, vec3(0.0031308))));
}

void main()
{
  float depth = texture(tDepth, vUv).r;
  if (depth >= 1.0) {
    discard;
  }
  vec4 colour = texture(tColor, vUv);
  if (uToDisplay != 0 && colour.a > 0.0) {
    colour.rgb = srgb_encode(clamp(colour.rgb / colour.a, 0.0, 1.0)) * colour.a;
  }
  outColor = colour;
  gl_FragDepth = depth;
}
