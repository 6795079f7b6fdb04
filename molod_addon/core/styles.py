"""
The render styles of a data set, one record each: what the style is called, how Auto counts
a level's error for it, how far from a point's centre it draws, and whether the spheres are
drawn under it.

Each layer finds a style's own code by its id, the key of :data:`STYLES`, in one table: the
pass that draws it (``render/passes/__init__.py:STYLE_PASSES``) and its Blender side, its
Realize builder and its panel lines (``blender/styles.py:BLENDER_STYLES``). Nothing else
compares a style's id (``tests/core/test_styles.py`` checks it), so a new style is a record
here, its pass and its Blender side.

Pure Python: no ``bpy``, no ``gpu``.
"""

from dataclasses import dataclass
from typing import Callable

from . import surface

__all__ = ["Style", "STYLES", "DEFAULT_STYLE"]


@dataclass(frozen=True)
class Style:
    """
    One render style.

    Attributes
    ----------
    name : str
        Its id: upper case, as every enumeration of molod and Blender's; the key of
        :data:`STYLES` and of the other layers' tables.
    label, description : str
        What the style choice (the Blender enum item, the command line's ``--style``) calls
        it and says of it.
    error_scale : float
        How many times Auto counts a level's recorded error (the Hausdorff distance between
        its spheres and its atoms, Å) against the pixel budget (:mod:`.selection`).
    reach_in_radii : callable
        ``reach_in_radii(item)`` -> float: how far from a point's centre the style may draw
        for :class:`~.frame.DrawItem` `item`, in the point's radii (1: within its sphere).
        The nearest depth of a frame (:func:`~.frame.nearest_depth`) grows the page boxes by
        it.
    draws_spheres : bool
        The impostor pass draws its points as spheres: the look itself, or what another
        look needs beneath it (the surface's lists are culled by the spheres' depth, and
        where a pixel's list finds no surface its sphere stays).
    """

    name: str
    label: str
    description: str
    error_scale: float
    reach_in_radii: Callable[[object], float]
    draws_spheres: bool


def _within_sphere(item):
    """A sphere draws within its radius."""
    return 1.0


def _within_influence(item):
    """The Gaussian surface reaches as far as a point's influence sphere
    (:func:`.surface.influence_radius`, N read each call, as the surface pass reads it)."""
    return float(surface.influence_radius(1.0, item.sharpness, n=surface.INFLUENCE_N))


#: Every render style, by its id, in the order the style choice lists them (appended only: a
#: .blend stores an enum by its items' positions).
STYLES = {style.name: style for style in (
    Style("SPHERES", "Spheres", "Each atom (or cluster) as its van der Waals sphere",
          error_scale=1.0, reach_in_radii=_within_sphere, draws_spheres=True),
    Style("SURFACE", "Surface", "The Gaussian molecular surface of the atoms drawn: smooth, "
                                "with colours blending at interfaces",
          error_scale=surface.SURFACE_ERROR_SCALE, reach_in_radii=_within_influence,
          draws_spheres=True),
)}
#: The style of a new data set.
DEFAULT_STYLE = "SPHERES"
