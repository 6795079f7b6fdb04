/* Depth of field (thin lens, molod_addon/core/dof.py) by gathering what each pixel's
 * neighbours scatter: a sample q spreads its premultiplied colour evenly over its circle of
 * confusion, so it adds colour / (area of its circle) to every pixel the circle covers. The
 * samples split into two layers, which keeps the near and the far field apart:
 *
 *   behind (q at the pixel's depth or farther): q reaches the pixel only as far as the pixel's
 *     own circle reaches, so a sharp pixel in front is not blurred over by the background;
 *     this layer is normalised by its weights (the pixel's own scene, blurred);
 *   in front (q nearer than the pixel): q reaches as far as its own circle, and the sum of its
 *     weights is the fraction of the pixel it covers, so a blurred foreground spreads over a
 *     sharp background and lets that background show through its blurred edge.
 *
 * result = front + (1 - coverage of front) * behind. Empty pixels lie at infinity and are
 * transparent; a plane alone comes out as the plane convolved with its circle. */

float view_depth(ivec2 pixel)
{
  float window = texelFetch(tDepth, pixel, 0).r;
  if (window >= 1.0) {
    return 1e30;
  }
  /* view depth from window depth (perspective): -z = P[3][2] / (ndc + P[2][2]) */
  return uDepthParams.y / (window * 2.0 - 1.0 + uDepthParams.x);
}

/* Signed diameter of the circle of confusion in pixels, limited to the largest drawn. */
float coc(float depth)
{
  float relative = depth >= 1e30 ? 1.0 : (depth - uFocus) / depth;
  return clamp(uCocScale * relative, -uMaxCoc, uMaxCoc);
}

void main()
{
  ivec2 pixel = ivec2(gl_FragCoord.xy);
  ivec2 last = textureSize(tColor, 0) - 1;
  float depth = view_depth(pixel);
  float own = abs(coc(depth));
  int reach = int(ceil(uMaxCoc * 0.5));
  vec4 behind = vec4(0.0);
  float behind_weight = 0.0;
  vec4 front = vec4(0.0);
  float front_weight = 0.0;
  for (int dy = -reach; dy <= reach; dy++) {
    for (int dx = -reach; dx <= reach; dx++) {
      float distance = length(vec2(dx, dy));
      if (distance > uMaxCoc * 0.5 + 0.5) {
        continue;
      }
      ivec2 sample_pixel = clamp(pixel + ivec2(dx, dy), ivec2(0), last);
      float sample_depth = view_depth(sample_pixel);
      float size = abs(coc(sample_depth));
      bool in_front = sample_depth < depth * (1.0 - uDepthTolerance);
      float radius = 0.5 * max(in_front ? size : min(size, own), 1.0);
      /* how much of the pixel the circle covers (one pixel of antialiasing at its rim) */
      float cover = clamp(radius - distance + 0.5, 0.0, 1.0);
      if (cover <= 0.0) {
        continue;
      }
      float weight = cover / max(3.14159265 * radius * radius, 1.0);
      vec4 colour = texelFetch(tColor, sample_pixel, 0);
      if (in_front) {
        front += weight * colour;
        front_weight += weight;
      }
      else {
        behind += weight * colour;
        behind_weight += weight;
      }
    }
  }
  float coverage = min(front_weight, 1.0);
  vec4 near = front_weight > 0.0 ? front * (coverage / front_weight) : vec4(0.0);
  vec4 far = behind_weight > 0.0 ? behind / behind_weight : vec4(0.0);
  outColor = near + (1.0 - coverage) * far;
}
