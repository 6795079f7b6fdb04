/* Depth-aware (bilateral) blur of the obscurance along uDirection, one axis per run: a
 * Gaussian over BLUR_RADIUS pixels each side whose weight falls to nothing for samples whose
 * view depth differs by uDepthTolerance or more, so that the shadow of a near part does not
 * bleed onto what lies behind it. Writes the blurred A in every channel and alpha 1: the last
 * run multiplies the colour by it (premultiplied colour keeps its alpha). Empty film: 1. */

void main()
{
  ivec2 pixel = ivec2(gl_FragCoord.xy);
  ivec2 size = textureSize(tDepth, 0);
  float depth = view_depth(pixel, vec2(size));
  if (depth >= EMPTY_DEPTH) {
    outColor = vec4(1.0);
    return;
  }
  float sum = 0.0;
  float weights = 0.0;
  for (int i = -BLUR_RADIUS; i <= BLUR_RADIUS; i++) {
    ivec2 sample_pixel = clamp(pixel + i * uDirection, ivec2(0), size - 1);
    float sample_depth = view_depth(sample_pixel, vec2(size));  /* empty film weighs 0 */
    float weight = exp(-float(i * i) / (0.5 * float(BLUR_RADIUS * BLUR_RADIUS))) *
                   max(1.0 - abs(sample_depth - depth) / uDepthTolerance, 0.0);
    sum += weight * texelFetch(tAo, sample_pixel, 0).r;
    weights += weight;
  }
  outColor = vec4(vec3(sum / weights), 1.0); /* the pixel itself weighs 1 */
}
