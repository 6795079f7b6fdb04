/* Ray-traced sphere: exact depth, view-space normal, Lambert + rim shading. */

void main()
{
  vec2 ndc = (gl_FragCoord.xy - frame.viewport.xy) / frame.viewport.zw * 2.0 - 1.0;
  vec4 near = frame.inverse_projection * vec4(ndc, -1.0, 1.0);
  vec4 far = frame.inverse_projection * vec4(ndc, 1.0, 1.0);
  vec3 origin = near.xyz / near.w;
  vec3 direction = normalize(far.xyz / far.w - origin);

  vec3 offset = origin - vCentre;
  float b = dot(offset, direction);
  float h = b * b - (dot(offset, offset) - vRadius * vRadius);
  if (h < 0.0) {
    discard;
  }
  float t = -b - sqrt(h);
  if (t < 0.0) {
    discard; /* the near plane cuts this sphere here */
  }
  vec3 hit = origin + t * direction;
  vec4 clip = frame.projection * vec4(hit, 1.0);
  float depth = clip.z / clip.w * 0.5 + 0.5;
  if (depth > 1.0) {
    discard;
  }
  gl_FragDepth = depth;

  vec3 normal = (hit - vCentre) / vRadius;
  float lambert = max(dot(normal, normalize(vec3(-0.35, 0.45, 1.0))), 0.0);
  float rim = pow(clamp(1.0 - dot(normal, -direction), 0.0, 1.0), 3.0);
  outColor = vec4(vColor.rgb * (0.3 + 0.7 * lambert) + 0.12 * rim, 1.0);
  outNormal = vec4(normal * 0.5 + 0.5, 1.0);
}
