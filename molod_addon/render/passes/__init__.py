"""
The render passes, in the order a frame runs them.

A pass is a class with ``reads`` and ``writes`` (the names of the targets it uses:
those of :class:`~..targets.TargetSet`, and ``"output"`` for the caller's frame buffer) and a
``run(frame)`` method that gets a :class:`~..context.FrameContext`. It binds the frame
buffer it draws into, sets the GPU state it needs and leaves depth test and depth writes off.
A new pass is a new module here and one entry in :data:`PASSES`.

The pass that draws a render style's own look says so in a ``style`` attribute, the style's
id (a key of :data:`...core.styles.STYLES`); :data:`STYLE_PASSES` finds it by that id.
"""

from .ambient_occlusion import AmbientOcclusionPass
from .composite import CompositePass
from .dof import DepthOfFieldPass
from .edges import EdgesPass
from .impostor import ImpostorPass
from .overlay import OverlayPass
from .surface import SurfacePass

__all__ = ["PASSES", "STYLE_PASSES"]

#: The passes of a frame, in order: the geometry, its shading by the screen-space effects
#: (before the debug overlay, which they leave alone), the lens, the caller's frame buffer.
PASSES = (ImpostorPass, SurfacePass, AmbientOcclusionPass, EdgesPass, OverlayPass,
          DepthOfFieldPass, CompositePass)
#: The pass that draws each render style, by the style's id.
STYLE_PASSES = {kind.style: kind for kind in PASSES if hasattr(kind, "style")}
