"""
The screen-space enhancements besides depth of field (:mod:`.dof`): ambient obscurance and
edges (outlines at depth jumps, halos behind silhouettes, thesis §4.4.2). Each is a frozen
set of parameters that checks itself; the passes of ``render/passes`` draw them.

Lengths are in world units (the renderer's view space: Blender units, where an imported data
set has 1 Å = :data:`~.units.BLENDER_UNITS_PER_ANGSTROM`), widths in output pixels.

Pure Python: no ``bpy``, no ``gpu``.
"""

import math
from dataclasses import dataclass

import numpy as np


__all__ = ["AmbientOcclusion", "Edges", "AO_SAMPLES", "AO_MAX_RADIUS_PIXELS",
           "EDGE_MAX_WIDTH", "EDGE_JUMP_PIXELS", "EDGE_FULL_HEIGHT", "DEPTH_CUE",
           "drawn_depth_range"]

#: Samples per pixel of the obscurance estimate (before the blur).
AO_SAMPLES = 16
#: The widest disc the obscurance samples, in output pixels: a radius that spans more on
#: screen shades as the radius this disc spans (the cost stays that of the samples).
AO_MAX_RADIUS_PIXELS = 128.0
#: The widest outline or halo, in output pixels (the pass reads a disc this wide).
EDGE_MAX_WIDTH = 16.0
#: The smallest depth jump that draws a line, in pixel footprints (the width of an output
#: pixel at the jump's depth): where atoms are under a pixel, the steps between neighbouring
#: atoms are not lines, only the jumps between parts many pixels deep are. A 640×360 frame of
#: the whole 1sva capsid (≈1.7 Å a pixel) otherwise outlines nearly every atom
#: (``make bench-look``, docs/benchmarks.md).
EDGE_JUMP_PIXELS = 8.0
#: The output height (rows) at which outlines and halos have their set widths; shorter images
#: draw them thinner in proportion, no thinner than a pixel (a line 2 px wide in a 360-row
#: image is as wide as 6 px in a 1080-row one).
EDGE_FULL_HEIGHT = 1080
#: The default depth cue: what lies at the far end of what is drawn is this much darker than
#: what lies at its near end (linearly between). In a lattice of 64 capsids it tells the near
#: copies from the far ones (``make bench-look``); a single capsid's far rim is shaded a little.
DEPTH_CUE = 0.4


def _check_finite(owner, **values):
    for name, value in values.items():
        if not math.isfinite(value):
            raise ValueError(f"{owner}: {name} must be a finite number (got {value})")


@dataclass(frozen=True)
class AmbientOcclusion:
    """
    Screen-space ambient obscurance, after McGuire et al.'s SAO (2012): each pixel's view-space
    point P with normal n (half-way between the drawn normal and the surface's over a quarter
    of the radius, so that the seams between atoms do not shade a flat sheet) samples
    :data:`AO_SAMPLES` neighbours Q on a spiral over the disc that a sphere of `radius` around
    P covers on screen (at most :data:`AO_MAX_RADIUS_PIXELS`), and is darkened by

        A = 1 − intensity · (6 / s) · Σ (1 − |v|² / r²)₊ · max(0, v·n − β) / |v|,   v = Q − P,

    clamped to 0..1: the sine of how far above P's tangent plane each neighbour lies, fading
    to nothing at the radius (β = 0.05 r leaves the flat and the gently curved unshadowed).
    Dimensionless, so a radius means the same at every zoom. A depth-aware blur then removes
    the spiral's noise without bleeding over depth edges.

    Attributes
    ----------
    radius : float
        r, world units (> 0): how far away geometry still shadows.
    intensity : float
        0..4; 0 leaves the picture unchanged.
    """

    radius: float
    intensity: float = 1.0

    def __post_init__(self):
        _check_finite("ambient occlusion", radius=self.radius, intensity=self.intensity)
        if not self.radius > 0:
            raise ValueError(f"ambient occlusion: the radius must be > 0 (got {self.radius:g})")
        if not 0 <= self.intensity <= 4:
            raise ValueError(f"ambient occlusion: the intensity must be within 0..4 "
                             f"(got {self.intensity:g})")


@dataclass(frozen=True)
class Edges:
    """
    Outlines and halos at depth jumps (thesis §4.4.2, Fig. 6.14).

    A pixel whose neighbour within `outline_width` pixels lies farther by a depth jump Δ is
    drawn darker (an outline on the near side of the jump) when the neighbour is nearer than
    the line's width there, which grows with the jump:

        w(Δ) = outline_width · clamp((Δ − d) / (3 d), 0, 1),    d = `depth_jump`,

    nothing below a jump of d (the depth steps between touching atoms, a sloping surface), the
    full width from 4 d (and where the neighbour is empty background). d is the larger of
    `depth_jump` and `jump_pixels` pixel footprints at the pixel's depth, so that a
    far view, whose atoms are under a pixel, outlines its parts and not each atom. The widths
    hold at `full_height` rows (:meth:`widths_at`). A pixel that lies behind
    a nearer silhouette within `halo_width` pixels is darkened by the halo, fading with the
    distance to the silhouette and growing with the jump in the same way: halos separate a part
    from what lies behind it. Halos are drawn over geometry only, not over empty film (where
    there is neither a colour nor a depth to give them).

    Attributes
    ----------
    depth_jump : float
        d, world units (> 0).
    outline_width, halo_width : float
        Output pixels, 0 (none) .. :data:`EDGE_MAX_WIDTH`.
    outline_strength, halo_strength : float
        0..1: the darkening at the full width.
    jump_pixels : float
        The smallest jump that draws, in output pixel footprints at its depth (>= 0; 0: the
        jump in world units alone).
    full_height : int
        The output height (rows, >= 1) at which the widths hold (:meth:`widths_at`).
    depth_cue : float
        0..1: the darkening of what lies at the far end of the depth drawn
        (:func:`drawn_depth_range`) against its near end, linear in depth between them.
    """

    depth_jump: float
    outline_width: float = 2.0
    outline_strength: float = 0.8
    halo_width: float = 0.0
    halo_strength: float = 0.5
    jump_pixels: float = EDGE_JUMP_PIXELS
    depth_cue: float = 0.0
    full_height: int = EDGE_FULL_HEIGHT

    def __post_init__(self):
        _check_finite("edges", depth_jump=self.depth_jump, outline_width=self.outline_width,
                      outline_strength=self.outline_strength, halo_width=self.halo_width,
                      halo_strength=self.halo_strength, jump_pixels=self.jump_pixels,
                      depth_cue=self.depth_cue)
        if not self.full_height >= 1:
            raise ValueError(f"edges: the full widths' height must be >= 1 row "
                             f"(got {self.full_height})")
        if not self.jump_pixels >= 0:
            raise ValueError(f"edges: the jump in pixels must be >= 0 (got {self.jump_pixels:g})")
        if not self.depth_jump > 0:
            raise ValueError(f"edges: the depth jump must be > 0 (got {self.depth_jump:g})")
        for name in ("outline_width", "halo_width"):
            if not 0 <= getattr(self, name) <= EDGE_MAX_WIDTH:
                raise ValueError(f"edges: the {name.replace('_', ' ')} must be within "
                                 f"0..{EDGE_MAX_WIDTH:g} pixels (got {getattr(self, name):g})")
        for name in ("outline_strength", "halo_strength", "depth_cue"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"edges: the {name.replace('_', ' ')} must be within 0..1 "
                                 f"(got {getattr(self, name):g})")

    def widths_at(self, height):
        """
        The outline's and the halo's widths (output pixels) in an image `height` rows tall:
        the set widths from `full_height` rows up, thinner in proportion below,
        but no thinner than one pixel (or the set width where that is less).

        Examples
        --------
        >>> Edges(depth_jump=2.0, outline_width=2.0, halo_width=4.0).widths_at(360)
        (1.0, 1.3333333333333333)
        >>> Edges(depth_jump=2.0, outline_width=2.0, halo_width=4.0).widths_at(2160)
        (2.0, 4.0)
        """
        scale = min(1.0, height / self.full_height)
        return tuple(max(min(width, 1.0), width * scale)
                     for width in (self.outline_width, self.halo_width))


def drawn_depth_range(plans):
    """
    The view depths (view units) between which what `plans` (:class:`~.frame.CopiesPlan`)
    draw lies: the nearest and farthest point of their visible pages' atoms, and of the
    copies drawn whole (loose: a box encloses its atoms), the near end no nearer than the
    camera. None where nothing is drawn.
    """
    near, far = [], []
    for plan in plans:
        selection = plan.selection
        whole = selection.whole >= 0 if selection.whole is not None else np.zeros(0, bool)
        for low, high in ((selection.near, selection.far),
                          (selection.copy_near[whole], selection.copy_far[whole])
                          if whole.any() else (np.zeros(0), np.zeros(0))):
            if len(low):
                near.append(low.min())
                far.append(high.max())
    if not near:
        return None
    return max(float(min(near)), 0.0), float(max(far))
