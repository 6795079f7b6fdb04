/* The view-space point of a pixel's depth sample, for screen passes that bind the frame's
 * clip-to-view matrix as uInverseProjection: `window` is the window depth (< 1) at `pixel`,
 * `size` the targets' size in pixels. */

vec3 view_point(ivec2 pixel, float window, vec2 size)
{
  vec2 ndc = (vec2(pixel) + 0.5) / size * 2.0 - 1.0;
  vec4 point = uInverseProjection * vec4(ndc, window * 2.0 - 1.0, 1.0);
  return point.xyz / point.w;
}
