"""
molod's Blender layer: the viewport draw handler, the MOLOD render engine, operators and
panels. It reads ``.lod`` files built by :mod:`preprocess` and keeps all pure logic (culling,
LOD choice, cache bookkeeping) in modules that import neither ``bpy`` nor ``gpu``.

The renderer and the user interface are built in the next stages of the project; until then
registering the extension adds nothing to Blender.
"""

CLASSES = ()


def register():
    import bpy

    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    import bpy

    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
