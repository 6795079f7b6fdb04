"""
molod's Blender layer: the MOLOD render engine, the viewport draw handler, operators and
panels. It reads ``.lod`` files built by :mod:`preprocess`; the pure logic (culling, LOD
choice, cache bookkeeping, the import job) lives in modules that import neither ``bpy`` nor
``gpu``: ``dataset``, ``frustum``, ``lod``, ``selection``, ``page_cache``, ``palette``,
``realize``, ``import_job``.

Registering touches neither the GPU nor the network; both work in background mode.
"""

#: Object scale of a data set: 1 Blender unit = 100 Å, so a 50 Å protein stands half a metre
#: tall beside the default cube and a 2,000 Å capsid twenty metres.
BLENDER_UNITS_PER_ANGSTROM = 0.01

_registered = False


def register():
    global _registered
    import bpy

    from . import handlers, properties, ui, viewport

    if _registered:
        return
    for cls in _classes():
        bpy.utils.register_class(cls)
    bpy.types.Object.molod = bpy.props.PointerProperty(type=properties.MolodDatasetSettings)
    bpy.types.Scene.molod = bpy.props.PointerProperty(type=properties.MolodSceneSettings)
    bpy.types.TOPBAR_MT_file_import.append(ui.menu_import)
    handlers.register()
    viewport.register()
    _registered = True


def unregister():
    global _registered
    import bpy

    from . import engine, handlers, operators, ui, viewport

    if not _registered:
        return
    operators.cancel_imports()
    viewport.unregister()
    handlers.unregister()
    bpy.types.TOPBAR_MT_file_import.remove(ui.menu_import)
    engine.release()
    del bpy.types.Object.molod
    del bpy.types.Scene.molod
    for cls in reversed(_classes()):
        bpy.utils.unregister_class(cls)
    _registered = False


def _classes():
    from . import engine, operators, properties, ui

    return properties.CLASSES + engine.CLASSES + operators.CLASSES + ui.CLASSES
