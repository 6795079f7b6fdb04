"""
molod's Blender layer: the MOLOD render engine (and, in the next stage, the viewport draw
handler, operators and panels). It reads ``.lod`` files built by :mod:`preprocess`; the pure
logic (culling, LOD choice, cache bookkeeping) lives in modules that import neither ``bpy``
nor ``gpu``: ``dataset``, ``frustum``, ``lod``, ``page_cache``, ``palette``.
"""

_registered = False


def register():
    global _registered
    import bpy

    from . import engine, properties

    if _registered:
        return
    for cls in properties.CLASSES + engine.CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Object.molod = bpy.props.PointerProperty(type=properties.MolodDatasetSettings)
    bpy.types.Scene.molod = bpy.props.PointerProperty(type=properties.MolodSceneSettings)
    _registered = True


def unregister():
    global _registered
    import bpy

    from . import engine, properties

    if not _registered:
        return
    engine.release()
    del bpy.types.Object.molod
    del bpy.types.Scene.molod
    for cls in reversed(properties.CLASSES + engine.CLASSES):
        bpy.utils.unregister_class(cls)
    _registered = False
