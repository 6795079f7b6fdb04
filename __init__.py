"""molod as a Blender extension: Blender loads this package and calls register()."""


def register():
    from .molod_addon import register as register_addon

    register_addon()


def unregister():
    from .molod_addon import unregister as unregister_addon

    unregister_addon()
