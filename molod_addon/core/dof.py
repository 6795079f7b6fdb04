"""
Depth of field of a thin lens, the model Cycles uses: a point at view depth z, seen through a
lens of focal length f and aperture diameter A = f / N (N the f-stop) focused at depth z_f,
images as a disc (the circle of confusion) of diameter on the sensor

    c = A · f · |z − z_f| / (z · (z_f − f)).

On screen that is ``c · W / sensor_width`` pixels, and since the projection's first entry is
``P[0, 0] = 2 f / sensor_width`` (whatever the sensor fit), the diameter in pixels is

    c_px = A · P[0, 0] · W / 2 · (z − z_f) / (z · (z_f − f)),

signed here: < 0 in front of the focus plane, > 0 behind it. Lengths are in one unit (Blender
units in the renderer, where a lens of ``lens`` mm is ``lens / 1000``, as Cycles takes it).

Pure numpy: no ``bpy``, no ``gpu``.
"""

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["DepthOfField", "MAX_COC_LIMIT"]

#: The largest circle of confusion a frame may ask for, in output pixels (diameter): the
#: gather reads every pixel of a disc this wide.
MAX_COC_LIMIT = 64.0


@dataclass(frozen=True)
class DepthOfField:
    """
    Attributes
    ----------
    focus_distance : float
        z_f: depth of the plane in focus along the view axis (world units).
    fstop : float
        N > 0.
    focal_length : float
        f (world units), less than `focus_distance`.
    max_coc : float
        Largest circle of confusion drawn, in output pixels (diameter), 1 .. MAX_COC_LIMIT;
        larger ones are drawn at this size (the cost of the gather grows with its square).
    """

    focus_distance: float
    fstop: float
    focal_length: float
    max_coc: float = 16.0

    def __post_init__(self):
        for name in ("focus_distance", "fstop", "focal_length", "max_coc"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"depth of field: {name} must be a finite number")
        if not self.fstop > 0:
            raise ValueError(f"depth of field: the f-stop must be > 0 (got {self.fstop:g})")
        if not 0 < self.focal_length < self.focus_distance:
            raise ValueError(f"depth of field: the focus distance ({self.focus_distance:g}) "
                             f"must lie beyond the focal length ({self.focal_length:g})")
        if not 1 <= self.max_coc <= MAX_COC_LIMIT:
            raise ValueError(f"depth of field: the largest circle of confusion must be within "
                             f"1..{MAX_COC_LIMIT:g} pixels (got {self.max_coc:g})")

    @property
    def aperture_diameter(self):
        """A = f / N, world units (Cycles' aperture radius is half of it)."""
        return self.focal_length / self.fstop

    def coc_scale(self, projection, width):
        """K such that the signed diameter in pixels is ``K · (z − z_f) / z``, for an image
        `width` pixels wide and a perspective `projection`."""
        return (self.aperture_diameter * float(projection[0][0]) * width / 2
                / (self.focus_distance - self.focal_length))

    def coc_pixels(self, depth, projection, width):
        """
        Signed circle of confusion (diameter, pixels) at view depth `depth` (world units,
        > 0; inf for nothing), not yet limited to :attr:`max_coc`.

        Returns
        -------
        ndarray, shape of `depth`
        """
        depth = np.asarray(depth, np.float64)
        with np.errstate(invalid="ignore"):
            relative = np.where(np.isinf(depth), 1.0,
                                (depth - self.focus_distance) / depth)
        return self.coc_scale(projection, width) * relative
