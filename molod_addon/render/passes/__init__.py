"""
The render passes, in the order a frame runs them.

A pass is a class with ``reads`` and ``writes`` (the names of the targets it uses:
those of :class:`~..targets.TargetSet`, and ``"output"`` for the caller's frame buffer) and a
``run(frame)`` method that gets a :class:`~..context.FrameContext`. It binds the frame
buffer it draws into, sets the GPU state it needs and leaves depth test and depth writes off.
A new pass is a new module here and one entry in :data:`PASSES`.
"""

from .ambient_occlusion import AmbientOcclusionPass
from .composite import CompositePass
from .dof import DepthOfFieldPass
from .edges import EdgesPass
from .impostor import ImpostorPass
from .overlay import OverlayPass
from .surface import SurfacePass

__all__ = ["PASSES"]

#: The passes of a frame, in order: the geometry, its shading by the screen-space effects
#: (before the debug overlay, which they leave alone), the lens, the caller's frame buffer.
PASSES = (ImpostorPass, SurfacePass, AmbientOcclusionPass, EdgesPass, OverlayPass,
          DepthOfFieldPass, CompositePass)
