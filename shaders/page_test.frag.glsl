/* A page's flag of the page test (page_test.vert.glsl): 1 drawn, 0 hidden. */

void main()
{
  outFlag = vec4(vFlag, 0.0, 0.0, 1.0);
}
