/* Outlines and halos at depth jumps (molod_addon/core/effects.py, thesis §4.4.2), and the
 * depth cue. Every
 * neighbour within the wider of the two widths is compared with where this pixel's surface
 * would continue to (its slope, so that a sloping surface has no jumps): one farther than that
 * (or empty film) puts this pixel on an outline if it lies within the line's width there,
 * which grows with the jump; a nearer one puts it in a halo that fades with the distance to
 * it. Jumps below the threshold (the larger of uDepthJump and uJumpPixels pixel footprints at
 * this pixel's depth: a far view outlines its parts, not each atom under a pixel) draw
 * nothing, those from 4 times it the full width. Writes the
 * darkening in every channel and alpha 1, which multiplies the colour. Empty film: 1. */

/* Surfaces steeper than this (depth per lateral distance, 63°) count as jumps: the rims of
 * spheres and silhouettes */
const float MAX_SLOPE = 2.0;

/* The change of depth per pixel along `step` at `pixel` (depth `depth`): the smaller of the
 * two one-sided differences (the other may cross a jump), limited to `limit`. */
float slope(ivec2 pixel, ivec2 step, float depth, vec2 size, float limit)
{
  float ahead = view_depth(clamp(pixel + step, ivec2(0), ivec2(size) - 1), size) - depth;
  float behind = depth - view_depth(clamp(pixel - step, ivec2(0), ivec2(size) - 1), size);
  float least = abs(ahead) < abs(behind) ? ahead : behind;
  return clamp(least, -limit, limit);
}

void main()
{
  ivec2 pixel = ivec2(gl_FragCoord.xy);
  ivec2 size = textureSize(tDepth, 0);
  float depth = view_depth(pixel, vec2(size));
  if (depth >= EMPTY_DEPTH) {
    outColor = vec4(1.0);
    return;
  }
  float pixel_size = (uPerspective != 0 ? depth : 1.0) / uPixelsPerUnit;
  vec2 gradient = vec2(slope(pixel, ivec2(1, 0), depth, vec2(size), MAX_SLOPE * pixel_size),
                       slope(pixel, ivec2(0, 1), depth, vec2(size), MAX_SLOPE * pixel_size));
  float threshold = max(uDepthJump, uJumpPixels * pixel_size);
  float line = 0.0;
  float halo = 0.0;
  int reach = int(ceil(max(uOutlineWidth, uHaloWidth)));
  for (int dy = -reach; dy <= reach; dy++) {
    for (int dx = -reach; dx <= reach; dx++) {
      float distance = length(vec2(dx, dy));
      ivec2 sample_pixel = pixel + ivec2(dx, dy);
      if (distance == 0.0 || distance > float(reach) + 0.5 ||
          any(lessThan(sample_pixel, ivec2(0))) || any(greaterThanEqual(sample_pixel, size)))
      {
        continue;
      }
      float jump = view_depth(sample_pixel, vec2(size)) -
                   (depth + dot(gradient, vec2(dx, dy)));
      float share = clamp((abs(jump) - threshold) / (3.0 * threshold), 0.0, 1.0);
      if (jump > 0.0) {
        /* the pixels nearest the jump are covered first, one more per width pixel */
        line = max(line, clamp(uOutlineWidth * share - distance + 1.0, 0.0, 1.0));
      }
      else if (uHaloWidth > 0.0) {
        halo = max(halo, share * clamp(1.0 - (distance - 1.0) / uHaloWidth, 0.0, 1.0));
      }
    }
  }
  /* the depth cue: darker towards the far end of what is drawn (uCueDepths: near, far) */
  float cue = 1.0 - uDepthCue * clamp((depth - uCueDepths.x) / (uCueDepths.y - uCueDepths.x),
                                      0.0, 1.0);
  outColor = vec4(vec3((1.0 - uOutlineStrength * line) * (1.0 - uHaloStrength * halo) * cue),
                  1.0);
}
