/* Ambient obscurance (molod_addon/core/effects.py, after McGuire et al.'s SAO): the point P
 * of this pixel, with normal n, samples SAMPLES neighbours on a spiral over the disc that a
 * sphere of uRadius around P covers on screen (at most uMaxRadiusPixels); each neighbour Q
 * above P's tangent plane shades it by the sine of its elevation, fading to nothing at the
 * radius. A rotation of the spiral per pixel turns the sampling pattern into noise that the
 * blur then removes. Neighbours off screen or on empty film are taken as open sky. Writes A
 * (1: unshadowed). */

const float TAU = 6.28318531;

/* The view-space point at `pixel`, false off screen or on empty film. */
bool surface_point(ivec2 pixel, ivec2 size, out vec3 point)
{
  if (any(lessThan(pixel, ivec2(0))) || any(greaterThanEqual(pixel, size))) {
    return false;
  }
  float window = texelFetch(tDepth, pixel, 0).r;
  point = view_point(pixel, window, vec2(size));
  return window < 1.0;
}

/* The surface's tangent along `step` at `point`: towards the neighbour on the side where the
 * depth changes least (the other may lie across a depth edge); false when neither exists. */
bool tangent(ivec2 pixel, ivec2 step, vec3 point, ivec2 size, out vec3 along)
{
  vec3 ahead, behind;
  bool has_ahead = surface_point(pixel + step, size, ahead);
  bool has_behind = surface_point(pixel - step, size, behind);
  if (has_ahead && (!has_behind || abs(ahead.z - point.z) <= abs(point.z - behind.z))) {
    along = ahead - point;
  }
  else {
    along = point - behind;
  }
  return has_ahead || has_behind;
}
/* turns of the spiral: an odd number that shares few angles with the pixel grid */
const float TURNS = 7.0;

void main()
{
  ivec2 pixel = ivec2(gl_FragCoord.xy);
  ivec2 size = textureSize(tDepth, 0);
  float window = texelFetch(tDepth, pixel, 0).r;
  if (window >= 1.0) {
    outAo = vec4(1.0);
    return;
  }
  vec3 point = view_point(pixel, window, vec2(size));
  float radius_pixels = uRadius * uPixelsPerUnit / (uPerspective != 0 ? -point.z : 1.0);
  /* a radius wider on screen than the largest disc shades as the radius that disc spans */
  float radius = uRadius * min(1.0, uMaxRadiusPixels / radius_pixels);
  radius_pixels = min(radius_pixels, uMaxRadiusPixels);
  /* The normal half-way between the drawn one and the surface's over a quarter of the
   * radius: the seams between touching spheres tilt the drawn normals, which alone would
   * shade a flat sheet of atoms twice as much as it is occluded (bench_effects.py; the
   * surface's normal alone loses the contact shade between atoms). A part too thin to span
   * that footprint keeps its drawn normal. */
  vec3 normal = normalize(texelFetch(tNormal, pixel, 0).xyz * 2.0 - 1.0);
  int reach = max(1, int(round(0.25 * radius_pixels)));
  vec3 along_x, along_y;
  if (tangent(pixel, ivec2(reach, 0), point, size, along_x) &&
      tangent(pixel, ivec2(0, reach), point, size, along_y))
  {
    vec3 smooth_normal = normalize(cross(along_x, along_y));
    smooth_normal = dot(smooth_normal, normal) < 0.0 ? -smooth_normal : smooth_normal;
    normal = normalize(normal + smooth_normal);
  }
  float radius2 = radius * radius;
  float bias = 0.05 * radius; /* flat and gently curved neighbourhoods stay unshadowed */
  /* interleaved gradient noise (Jimenez 2014) */
  float spin = TAU * fract(52.9829189 * fract(dot(gl_FragCoord.xy, vec2(0.06711056,
                                                                          0.00583715))));
  float sum = 0.0;
  for (int i = 0; i < SAMPLES; i++) {
    float along = (float(i) + 0.5) / float(SAMPLES);
    float angle = spin + TAU * TURNS * along;
    ivec2 sample_pixel = pixel + ivec2(round(radius_pixels * along *
                                             vec2(cos(angle), sin(angle))));
    if (sample_pixel == pixel || any(lessThan(sample_pixel, ivec2(0))) ||
        any(greaterThanEqual(sample_pixel, size)))
    {
      continue;
    }
    float sample_window = texelFetch(tDepth, sample_pixel, 0).r;
    if (sample_window >= 1.0) {
      continue;
    }
    vec3 v = view_point(sample_pixel, sample_window, vec2(size)) - point;
    float vv = dot(v, v);
    float falloff = max(1.0 - vv / radius2, 0.0);
    sum += falloff * max(dot(v, normal) - bias, 0.0) * inversesqrt(vv + 1e-4 * radius2);
  }
  outAo = vec4(clamp(1.0 - uIntensity * 6.0 / float(SAMPLES) * sum, 0.0, 1.0));
}
