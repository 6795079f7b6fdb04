/* Ray-traced sphere: exact depth, view-space normal, Lambert + rim shading. */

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
  outColor = vec4(shade(vColor.rgb, normal, direction), 1.0);
  outNormal = vec4(normal * 0.5 + 0.5, 1.0);
}
