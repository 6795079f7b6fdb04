"""
molod's add-on, in three layers that import only downwards:

``core/``
    Pure logic, numpy only (no ``bpy``, ``gpu`` or ``mathutils``): data sets, culling, LOD
    choice, the page cache, the frame plan, colours, the import job.
``render/``
    The renderer, with ``gpu`` and no ``bpy``: GPU pages, targets, programs and passes.
``blender/``
    Everything that imports ``bpy``: the MOLOD render engine, the viewport draw handler,
    operators, panels, properties, handlers, and the scene as the renderer sees it.

The command line (``python -m molod_addon render``, :mod:`.cli`) stands on all three.
Registering touches neither the GPU nor the network; both work in background mode.
"""


def register():
    from .blender import register as register_blender

    register_blender()


def unregister():
    from .blender import unregister as unregister_blender

    unregister_blender()
