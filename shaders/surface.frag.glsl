/* The Gaussian surface (Bruckner 2019, thesis 4.3), one pixel at a time from the lists that
 * surface_lists.frag.glsl built. The field F(p) = sum_i exp(s_i (1 - |p - c_i|^2 / r_i^2)) over
 * the pixel's entries is the density sum_i exp(-s |p - c_i|^2 / r_i^2) divided by its
 * iso-value exp(-s), so the surface is F = 1, and one lone sphere's surface is that sphere.
 *
 * The nearest MAX_LIST entries are kept, sorted by where the ray enters their sphere of
 * influence; the ray is marched through the union of those spheres in steps of uStep times the
 * smallest kernel radius over sqrt(sharpness), jumping the gaps between them, and the first
 * crossing is refined by bisection. Colour is the kernel-weighted mean of the entries' colours,
 * the normal the field's gradient. Where the ray finds no surface the pixel keeps what the
 * impostor pass drew; the depth test (LESS_EQUAL against the impostors' depth) keeps the
 * nearer of the two. */

#define MAX_STEPS 512
#define BISECTIONS 16

float enter[MAX_LIST];
float leave[MAX_LIST];
vec4 centre[MAX_LIST]; /* view-space centre, sharpness */
float radius[MAX_LIST];
uint colour[MAX_LIST];
int n = 0;

float field(vec3 p)
{
  float total = 0.0;
  for (int i = 0; i < n; i++) {
    vec3 d = p - centre[i].xyz;
    total += exp(centre[i].w * (1.0 - dot(d, d) / (radius[i] * radius[i])));
  }
  return total;
}

/* Keep the entry if it is among the MAX_LIST nearest, in order of `t_enter`. */
void insert(float t_enter, float t_leave, vec4 c, float r, uint rgba)
{
  if (n == MAX_LIST && t_enter >= enter[MAX_LIST - 1]) {
    return;
  }
  int i = min(n, MAX_LIST - 1);
  while (i > 0 && enter[i - 1] > t_enter) {
    enter[i] = enter[i - 1];
    leave[i] = leave[i - 1];
    centre[i] = centre[i - 1];
    radius[i] = radius[i - 1];
    colour[i] = colour[i - 1];
    i--;
  }
  enter[i] = t_enter;
  leave[i] = t_leave;
  centre[i] = c;
  radius[i] = r;
  colour[i] = rgba;
  n = min(n + 1, MAX_LIST);
}

void main()
{
  uint entry = imageLoad(heads, ivec2(gl_FragCoord.xy)).r;
  if (entry == 0u) {
    discard;
  }
  vec3 origin, direction;
  view_ray(origin, direction);
  float finest = 1e30;
  float sharpest = 0.0;
  while (entry != 0u) {
    ivec2 texel = ivec2(int(entry % uint(NODE_WIDTH)), int(entry / uint(NODE_WIDTH)));
    uvec4 link = imageLoad(nodeLinks, texel);
    vec4 c = imageLoad(nodeCentres, texel);
    entry = link.x;
    float r = uintBitsToFloat(link.z);
    float influence = r * sqrt(1.0 + log(uInfluenceN) / c.w);
    float t_enter, t_leave;
    if (!ray_sphere(origin, direction, c.xyz, influence, t_enter, t_leave)) {
      continue; /* pushed for this pixel, so only rounding can tell otherwise */
    }
    insert(uintBitsToFloat(link.y), t_leave, c, r, link.w);
    finest = min(finest, r);
    sharpest = max(sharpest, c.w);
  }
  float step = uStep * finest / sqrt(sharpest);
  float t = enter[0];
  if (field(origin + t * direction) >= 1.0) {
    discard; /* inside the surface where the ray starts: the near plane cuts it */
  }
  float reach = -1.0; /* farthest exit of the spheres entered so far */
  int entered = 0;
  bool found = false;
  for (int k = 0; k < MAX_STEPS; k++) {
    while (entered < n && enter[entered] <= t) {
      reach = max(reach, leave[entered]);
      entered++;
    }
    if (t >= reach) { /* in a gap between spheres of influence: no surface there */
      if (entered == n) {
        break;
      }
      t = enter[entered];
      continue;
    }
    float next = min(t + step, reach);
    if (field(origin + next * direction) >= 1.0) {
      float low = t, high = next;
      for (int j = 0; j < BISECTIONS; j++) {
        float middle = 0.5 * (low + high);
        if (field(origin + middle * direction) >= 1.0) {
          high = middle;
        }
        else {
          low = middle;
        }
      }
      t = high;
      found = true;
      break;
    }
    t = next;
  }
  if (!found) {
    discard;
  }
  vec3 hit = origin + t * direction;
  float depth = window_depth(hit);
  if (depth > 1.0) {
    discard;
  }
  float total = 0.0;
  vec3 gradient = vec3(0.0);
  vec4 mixed = vec4(0.0);
  for (int i = 0; i < n; i++) {
    vec3 d = hit - centre[i].xyz;
    float r2 = radius[i] * radius[i];
    float g = exp(centre[i].w * (1.0 - dot(d, d) / r2));
    total += g;
    gradient += g * centre[i].w * d / r2;
    mixed += g * unpackUnorm4x8(colour[i]);
  }
  vec3 normal = normalize(gradient);
  gl_FragDepth = depth;
  outColor = vec4(shade(mixed.rgb / total, normal, direction), 1.0);
  outNormal = vec4(normal * 0.5 + 0.5, 1.0);
}
