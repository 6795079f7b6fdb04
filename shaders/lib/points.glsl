/* Decoding the points of a .lod (preprocess/pointcode.py) and their colours, as the textures
 * hold them: RADIUS_LOG_MIN and RADIUS_LOG_STEP are defined from the encoder's constants. */

float decode_radius(uint code)
{
  return exp(RADIUS_LOG_MIN + float(code) * RADIUS_LOG_STEP);
}

vec4 decode_colour(vec4 texel)
{
  return unpackUnorm4x8(floatBitsToUint(texel.r));
}
