/* What the programs that trace a surface per pixel share (they bind the FrameData block as
 * `frame`): the view-space ray through the pixel's centre, where it meets a sphere, the window
 * depth of a view-space point, and the lighting of a surface point. */

void view_ray(out vec3 origin, out vec3 direction)
{
  vec2 ndc = (gl_FragCoord.xy - frame.viewport.xy) / frame.viewport.zw * 2.0 - 1.0;
  vec4 near = frame.inverse_projection * vec4(ndc, -1.0, 1.0);
  vec4 far = frame.inverse_projection * vec4(ndc, 1.0, 1.0);
  origin = near.xyz / near.w;
  direction = normalize(far.xyz / far.w - origin);
}

/* Whether the ray (unit `direction`) meets the sphere, and the ray parameters where it enters
 * and leaves it (negative: behind the origin). */
bool ray_sphere(vec3 origin, vec3 direction, vec3 centre, float radius, out float enter,
                out float leave)
{
  vec3 offset = origin - centre;
  float b = dot(offset, direction);
  /* r^2 less the squared distance of the centre from the ray, from the vector between them
   * (Haines et al., Ray Tracing Gems, ch. 7): the usual b^2 - (|offset|^2 - r^2) loses the
   * radius to float32 rounding when the ray starts far from a small sphere (at 3000 A an atom's
   * r^2 is 3e-7 of b^2: its silhouette and normals came out noisy) */
  vec3 across = offset - b * direction;
  float h = radius * radius - dot(across, across);
  if (h < 0.0) {
    return false;
  }
  enter = -b - sqrt(h);
  leave = -b + sqrt(h);
  return true;
}

float window_depth(vec3 view_point)
{
  vec4 clip = frame.projection * vec4(view_point, 1.0);
  return clip.z / clip.w * 0.5 + 0.5;
}

/* Lambert + rim light of a point of `colour` with view-space `normal`, seen along `direction`. */
vec3 shade(vec3 colour, vec3 normal, vec3 direction)
{
  float lambert = max(dot(normal, LIGHT_DIRECTION), 0.0);
  float rim = pow(clamp(1.0 - dot(normal, -direction), 0.0, 1.0), 3.0);
  return colour * (LIGHT_AMBIENT + LIGHT_DIFFUSE * lambert) + LIGHT_RIM * rim;
}

/* shade() as one pixel sees a sphere whose surface stands for atoms of `atom_px` pixels'
 * radius on screen. Where atoms are smaller than a pixel, the pixel averages the light over
 * their discs, so the light falls on the mean normal of what the pixel covers: the normal
 * moves towards the mean over a disc, 2/3 of the way to the viewer, by the share of an atom's
 * disc that one pixel covers, 1 / (pi atom_px^2) (at most 1); the rim light moves towards its
 * mean over a disc, RIM_DISC_MEAN. An atom many pixels wide is shaded as shade() does
 * (core/shading.py is the same light on the CPU). */
vec3 shade_footprint(vec3 colour, vec3 normal, vec3 direction, float atom_px)
{
  float averaged = min(1.0, 1.0 / (3.14159265 * max(atom_px * atom_px, 1e-12)));
  vec3 mean_normal = mix(normal, direction * (-2.0 / 3.0), averaged);
  float lambert = max(dot(mean_normal, LIGHT_DIRECTION), 0.0);
  float rim = mix(pow(clamp(1.0 - dot(normal, -direction), 0.0, 1.0), 3.0), RIM_DISC_MEAN,
                  averaged);
  return colour * (LIGHT_AMBIENT + LIGHT_DIFFUSE * lambert) + LIGHT_RIM * rim;
}
