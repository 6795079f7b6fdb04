void main()
{
  outColor = vColor;
  outNormal = vec4(0.5, 0.5, 1.0, 1.0);
}
