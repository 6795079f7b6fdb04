/* Occlusion culling against the depth drawn by earlier bands of the same frame
 * (molod_addon/core/occlusion.py, whose DepthPyramid models this test): `fine` holds the
 * farthest depth of each DEPTH_TEXEL x DEPTH_TEXEL pixels, `coarse` that of each
 * PYRAMID_FACTOR x PYRAMID_FACTOR texels of `fine`. */

/* Whether a screen rectangle (pixels: x0, y0, x1, y1) whose nearest window depth is
 * `near_depth` lies behind everything drawn over all of it: tested over `fine` where it covers
 * at most POINT_SPAN texels each way, else over `coarse` where it covers at most `span`; a
 * larger one is never hidden. */
bool pyramid_hidden(sampler2D fine, sampler2D coarse, vec4 rect, float near_depth, int span)
{
  ivec2 size = textureSize(fine, 0);
  ivec4 cells = clamp(ivec4(floor(rect / float(DEPTH_TEXEL))), ivec4(0),
                      ivec4(size - 1, size - 1));
  float farthest = 0.0;
  if (max(cells.z - cells.x, cells.w - cells.y) < POINT_SPAN) {
    for (int y = cells.y; y <= cells.w; y++) {
      for (int x = cells.x; x <= cells.z; x++) {
        farthest = max(farthest, texelFetch(fine, ivec2(x, y), 0).r);
      }
    }
  }
  else {
    cells /= PYRAMID_FACTOR;
    if (max(cells.z - cells.x, cells.w - cells.y) >= span) {
      return false;
    }
    for (int y = cells.y; y <= cells.w; y++) {
      for (int x = cells.x; x <= cells.z; x++) {
        farthest = max(farthest, texelFetch(coarse, ivec2(x, y), 0).r);
      }
    }
  }
  return near_depth > farthest + DEPTH_MARGIN;
}

/* Whether a rectangle (pixels) lies wholly off a viewport of `size` pixels. */
bool off_screen(vec4 rect, vec2 size)
{
  return rect.z < 0.0 || rect.w < 0.0 || rect.x >= size.x || rect.y >= size.y;
}
