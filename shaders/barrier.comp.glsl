/* Nothing: Blender issues a memory barrier after every compute dispatch, and there is no other
 * way to ask for one between a pass that writes images and a pass that reads them. */

void main()
{
}
