/* Ray-traced sphere: exact depth, view-space normal, Lambert + rim shading averaged over what
 * one pixel covers of the atoms the sphere stands for (shade_footprint: a coarse point's atoms
 * are taken to be ATOM_RADIUS Å in radius, an atom is its own sphere). */

void main()
{
  vec3 origin, direction;
  view_ray(origin, direction);

  float t, leave;
  if (!ray_sphere(origin, direction, vCentre, vRadius, t, leave)) {
    discard;
  }
  if (t < 0.0) {
    discard; /* the near plane cuts this sphere here */
  }
  vec3 hit = origin + t * direction;
  float depth = window_depth(hit);
  if (depth > 1.0) {
    discard;
  }
  gl_FragDepth = depth;

  vec3 normal = (hit - vCentre) / vRadius;
  /* pixels per view unit at the sphere's depth */
  float pixels_per_unit = 0.5 * frame.viewport.w * frame.projection[1][1]
                          / (frame.projection[3][3] == 0.0 ? max(-vCentre.z, 1e-20) : 1.0);
  float atom_px = vAtomRadius * pixels_per_unit;
  outColor = vec4(shade_footprint(vColor.rgb, normal, direction, atom_px), 1.0);
  outNormal = vec4(normal * 0.5 + 0.5, 1.0);
}
