"""
The Blender layer: everything that imports ``bpy``. :func:`register` adds the MOLOD render
engine, the viewport draw handler, operators, panels, the settings of data set objects and
scenes, the add-on's preferences, the File > Import, File > External Data and View > Cameras
entries and the load/save handlers;
:func:`unregister` removes them and frees the GPU resources.
"""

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
    bpy.types.TOPBAR_MT_file_external_data.append(ui.menu_external_data)
    bpy.types.VIEW3D_MT_view_cameras.append(ui.menu_cameras)
    handlers.register()
    viewport.register()
    _registered = True


def unregister():
    global _registered
    import bpy

    from . import handlers, operators, scene, ui, viewport

    if not _registered:
        return
    operators.cancel_imports()
    operators.cancel_listings()
    viewport.unregister()
    handlers.unregister()
    bpy.types.TOPBAR_MT_file_import.remove(ui.menu_import)
    bpy.types.TOPBAR_MT_file_external_data.remove(ui.menu_external_data)
    bpy.types.VIEW3D_MT_view_cameras.remove(ui.menu_cameras)
    scene.release()
    del bpy.types.Object.molod
    del bpy.types.Scene.molod
    for cls in reversed(_classes()):
        bpy.utils.unregister_class(cls)
    _registered = False


def _classes():
    from . import colour_panel, engine, operators, preferences, properties, ui

    return (properties.CLASSES + preferences.CLASSES + engine.CLASSES + operators.CLASSES
            + colour_panel.CLASSES + ui.CLASSES)
