"""
The renderer's named render targets (textures a pass reads or writes), made, resized and
freed in one place.

A frame draws into one :class:`TargetSet` of its size: ``colour`` (linear RGBA,
premultiplied), ``normal`` (view-space normal, 0.5-biased) and ``depth`` (window depth), bound
together as the ``gbuffer`` frame buffer. Sets of a few sizes are kept at once, so that 3D
views of different sizes drawing in turn do not reallocate theirs every frame. Passes may
add targets of their own to a set with :meth:`TargetSet.texture`.
"""

from .gpu_clock import CLOCK

__all__ = ["TargetSet", "Targets"]

# target sizes kept at once (one per 3D view, typically)
_KEPT_SIZES = 4


class TargetSet:
    """The targets of one size."""

    def __init__(self, width, height):
        import gpu

        self.size = (width, height)
        with CLOCK.call():
            self._textures = {
                "colour": gpu.types.GPUTexture((width, height), format="RGBA16F"),
                "normal": gpu.types.GPUTexture((width, height), format="RGBA16F"),
                "depth": gpu.types.GPUTexture((width, height), format="DEPTH_COMPONENT32F"),
            }
        self.gbuffer = gpu.types.GPUFrameBuffer(
            depth_slot=self["depth"], color_slots=(self["colour"], self["normal"]))

    def __getitem__(self, name):
        return self._textures[name]

    def texture(self, name, size, format):
        """Target `name`, made on first use at `size` ((width, height)) and `format`."""
        if name not in self._textures:
            import gpu

            with CLOCK.call():
                self._textures[name] = gpu.types.GPUTexture(size, format=format)
        return self._textures[name]


class Targets:
    """The target sets of the last few sizes drawn."""

    def __init__(self):
        self._by_size = {}
        self.current = None

    def ensure(self, width, height):
        """The set of this size, made or kept; it becomes :attr:`current`."""
        targets = self._by_size.pop((width, height), None) or TargetSet(width, height)
        self._by_size[(width, height)] = targets  # most recent last
        while len(self._by_size) > _KEPT_SIZES:
            del self._by_size[next(iter(self._by_size))]
        self.current = targets
        return targets
