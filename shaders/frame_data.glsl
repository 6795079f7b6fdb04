/* Per data set and frame, in a uniform buffer (std140). Matrices map object space (Å) to
 * view space and view space to clip space; distance_band is (threshold - tolerance,
 * 2 tolerance, level offset, unused) of the DISTANCE mode, in Å. */
struct FrameData {
  mat4 model_view;
  mat4 projection;
  mat4 inverse_projection;
  vec4 viewport;
  vec4 distance_band;
};
