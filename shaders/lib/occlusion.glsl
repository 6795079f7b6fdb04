/* Occlusion culling against the depth drawn by earlier bands of the same frame
 * (molod_addon/core/occlusion.py, whose DepthPyramid models this test): three levels of a
 * maximum-depth pyramid, `level0` the farthest depth of each DEPTH_TEXEL x DEPTH_TEXEL pixels,
 * each next one that of PYRAMID_FACTOR x PYRAMID_FACTOR texels of the one before. */

/* The farthest depth of `level` over texels `cells` (x0, y0, x1, y1). */
float farthest_over(sampler2D level, ivec4 cells)
{
  float farthest = 0.0;
  for (int y = cells.y; y <= cells.w; y++) {
    for (int x = cells.x; x <= cells.z; x++) {
      farthest = max(farthest, texelFetch(level, ivec2(x, y), 0).r);
    }
  }
  return farthest;
}

/* Whether a screen rectangle (pixels: x0, y0, x1, y1) whose nearest window depth is
 * `near_depth` lies behind everything drawn over all of it: tested over the finest level
 * where it covers fewer than `span` texels each way; a larger one is never hidden. */
bool pyramid_hidden(sampler2D level0, sampler2D level1, sampler2D level2, vec4 rect,
                    float near_depth, int span)
{
  ivec2 size = textureSize(level0, 0);
  ivec4 cells = clamp(ivec4(floor(rect / float(DEPTH_TEXEL))), ivec4(0),
                      ivec4(size - 1, size - 1));
  float farthest;
  if (max(cells.z - cells.x, cells.w - cells.y) < span) {
    farthest = farthest_over(level0, cells);
  }
  else {
    cells /= PYRAMID_FACTOR;
    if (max(cells.z - cells.x, cells.w - cells.y) < span) {
      farthest = farthest_over(level1, cells);
    }
    else {
      cells /= PYRAMID_FACTOR;
      if (max(cells.z - cells.x, cells.w - cells.y) >= span) {
        return false;
      }
      farthest = farthest_over(level2, cells);
    }
  }
  return near_depth > farthest + DEPTH_MARGIN;
}

/* Whether a rectangle (pixels) lies wholly off a viewport of `size` pixels. */
bool off_screen(vec4 rect, vec2 size)
{
  return rect.z < 0.0 || rect.w < 0.0 || rect.x >= size.x || rect.y >= size.y;
}
