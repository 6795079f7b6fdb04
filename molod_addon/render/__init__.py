"""
The renderer, with Blender's ``gpu`` module and no ``bpy``: :mod:`.renderer` applies the
frame plans of :mod:`..core.frame` and runs the passes of :mod:`.passes` over the targets of
:mod:`.targets`; :mod:`.pages` holds the GPU pages, :mod:`.shaders` the programs and
:mod:`.uniforms` the uniform blocks.
"""
