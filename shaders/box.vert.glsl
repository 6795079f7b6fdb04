/* Debug overlay: page boxes as lines, coloured per page. */

void main()
{
  vColor = aColor;
  gl_Position = uModelViewProjection * vec4(aPosition, 1.0);
}
