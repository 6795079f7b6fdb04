/* Copies a colour texture, texel for texel. */

void main()
{
  outColor = texelFetch(tColor, ivec2(gl_FragCoord.xy), 0);
}
