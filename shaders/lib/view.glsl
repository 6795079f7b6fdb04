/* A pixel's depth as a view-space point, for screen passes that bind the depth target as
 * tDepth and the frame's clip-to-view matrix as uInverseProjection: `window` is the window
 * depth (< 1) at `pixel`, `size` the targets' size in pixels. */

vec3 view_point(ivec2 pixel, float window, vec2 size)
{
  vec2 ndc = (vec2(pixel) + 0.5) / size * 2.0 - 1.0;
  vec4 point = uInverseProjection * vec4(ndc, window * 2.0 - 1.0, 1.0);
  return point.xyz / point.w;
}

/* The view depth of what `pixel` shows; EMPTY_DEPTH where it shows nothing. */
const float EMPTY_DEPTH = 1e30;

float view_depth(ivec2 pixel, vec2 size)
{
  float window = texelFetch(tDepth, pixel, 0).r;
  return window >= 1.0 ? EMPTY_DEPTH : -view_point(pixel, window, size).z;
}
