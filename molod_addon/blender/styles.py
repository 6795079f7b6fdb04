"""
The Blender side of each render style (:data:`..core.styles.STYLES`), by the style's id:
what Realize makes of it and the lines of the Last frame panel that only it has (the
settings only it uses say so in :data:`..core.settings.SETTINGS`, their ``belongs_to``). The core record says what a style
is, its pass (``render/passes``) how it is drawn; this says where it appears in Blender.
"""

from dataclasses import dataclass
from typing import Callable

from ..core.realize import realized_points, realized_prototypes, realized_surface
from .realize_objects import instanced_object, points_object, surface_object

__all__ = ["BlenderStyle", "BLENDER_STYLES"]


@dataclass(frozen=True)
class BlenderStyle:
    """
    A render style in Blender.

    Attributes
    ----------
    realize : callable
        ``realize(context, item, views, output_height, name, offset, settings)`` ->
        ``(object, words)``: the Blender object Realize makes of
        :class:`~..core.frame.DrawItem` `item` for the cameras `views` (model-view and
        projection pairs, :func:`~..core.realize.needed_levels`) at a render
        `output_height` pixels high, named `name`, its coordinates the file's moved by
        `offset` (Å, (3,), float32), with data set `settings` (``obj.molod``); and the
        report's words for what it holds. Reads the ``.lod`` before it makes anything, so
        that a :class:`~..core.errors.LodFormatError` leaves the scene as it was.
    statistics : callable
        ``statistics(stats)`` -> list of (text, icon): lines of the Last frame panel from
        the data set's last frame (:meth:`~..core.frame.FrameStats.as_dict`, with the
        frame's own keys).
    """

    realize: Callable
    statistics: Callable


def _realize_spheres(context, item, views, output_height, name, offset, settings):
    """Points with their radius and colour; an instanced file's as Blender instances of its
    prototypes, which hold each prototype's points once."""
    if item.dataset.instanced:
        prototypes = realized_prototypes(item, views, output_height)
        return instanced_object(context, name, prototypes, offset), _instanced_said(prototypes)
    position, radius, colour = realized_points(item, views, output_height)
    return (points_object(context, name, position + offset, radius, colour),
            f"{len(position):,} points")


def _instanced_said(prototypes):
    """The report's words for `prototypes`: the points placed, the points Blender holds and
    the copies (the pages, one a copy of each stored page) that place them."""
    placed = sum(p.placed_points for p in prototypes)
    held = sum(len(p.position) for p in prototypes)
    copies = sum(len(p.pages) for p in prototypes)
    if len(prototypes) == 1:
        return f"{placed:,} points ({held:,} points × {copies:,} copies, instanced)"
    return (f"{placed:,} points ({held:,} points of {len(prototypes)} prototypes placed "
            f"{copies:,} times, instanced)")


def _realize_surface(context, item, views, output_height, name, offset, settings):
    """One mesh of the Gaussian surface at the data set's mesh spacing, of every copy of an
    instanced file too: one copy's surface lacks its neighbours' field where they touch."""
    surface = realized_surface(item, views, output_height, settings.mesh_spacing)
    target = surface_object(context, name, surface.vertices + offset, surface.quads,
                            surface.colour)
    return target, (f"a surface of {len(surface.quads):,} faces from {surface.points:,} "
                    f"points on a {surface.spacing:.2g} Å grid")


def _no_statistics(stats):
    return []


def _surface_statistics(stats):
    """The surface's lists (the frame's, shared by its surface data sets)."""
    lines = [(f"Surface: {stats['surface_entries']:,} entries", "NONE"),
             (f"    longest list {stats['surface_max_list']}", "NONE")]
    if stats["surface_overflow"]:
        lines += [(f"{stats['surface_overflow']:,} entries over", "INFO"),
                  ("the GPU budget left out", "BLANK1")]
    return lines


#: The Blender side of each render style, by its id (every key of
#: :data:`..core.styles.STYLES`).
BLENDER_STYLES = {
    "SPHERES": BlenderStyle(realize=_realize_spheres, statistics=_no_statistics),
    "SURFACE": BlenderStyle(realize=_realize_surface, statistics=_surface_statistics),
}
