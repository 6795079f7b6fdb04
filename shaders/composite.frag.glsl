/* Copies the renderer's colour into the caller's framebuffer with its depth, so that the
 * molecules depth-test against what the caller has drawn; empty pixels are left alone. A
 * pixel with colour but no depth (the blurred rim that depth of field spreads beyond a
 * silhouette) lies behind everything: it shows only where the caller drew nothing.
 * The colour is linear and premultiplied. Blender shows what add-ons draw into a 3D view
 * through a 2.2 power, so for that target the sRGB encoding of the colour is written raised
 * to 2.2: the screen then shows the colour a render shows. A supersampled frame gives each
 * output pixel the mean colour and the nearest depth of its block of samples, as
 * Renderer.read_frame does. */

void main()
{
  vec4 colour;
  float depth;
  if (uSupersampling <= 1) {
    colour = texture(tColor, vUv);
    depth = texture(tDepth, vUv).r;
  }
  else {
    ivec2 base = ivec2(vUv * vec2(textureSize(tColor, 0) / uSupersampling)) * uSupersampling;
    colour = vec4(0.0);
    depth = 1.0;
    for (int j = 0; j < uSupersampling; j++) {
      for (int i = 0; i < uSupersampling; i++) {
        ivec2 sample_texel = base + ivec2(i, j);
        colour += texelFetch(tColor, sample_texel, 0);
        depth = min(depth, texelFetch(tDepth, sample_texel, 0).r);
      }
    }
    colour /= float(uSupersampling * uSupersampling);
  }
  if (colour.a <= 0.0) {
    discard;
  }
  if (uOverlayTarget != 0) {
    vec3 encoded = srgb_encode(clamp(colour.rgb / colour.a, 0.0, 1.0));
    colour.rgb = pow(encoded, vec3(2.2)) * colour.a;
  }
  outColor = colour;
  /* the depth target has a near plane of its own: its depth to the caller's (uDepthMap) */
  gl_FragDepth = depth < 1.0 ? min(depth * uDepthMap.x + uDepthMap.y, 1.0) : 1.0;
}
