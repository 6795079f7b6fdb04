"""
When the points of a run may be drawn as point sprites: one vertex a point instead of an
instanced quad of four.

A point drawn as a sprite is a square around the part of its sphere's screen rectangle that
lies on the screen (``shaders/impostor.vert.glsl``): the same pixels are ray-traced as with
the quad, and the vertex stage runs once a point instead of four times (on Mesa's llvmpipe,
which runs it on the CPU, that was most of every frame's time). The square's centre lies on
the screen, since a point is clipped by its centre. What a sprite cannot do is be larger than
the driver's largest point (at least 64 pixels on every GPU Blender runs on), so a run is
drawn as sprites only where its largest sphere, seen from the nearest its records reach,
stays within :data:`SPRITE_PIXELS`: where its largest radius times its largest
:func:`sprite_scales` is at most :func:`sprite_limit`.

Pure numpy: no ``bpy``, no ``gpu``.
"""

import math

import numpy as np

from ._preprocess import unpack_points

__all__ = ["SPRITE_PIXELS", "sprite_scales", "sprite_limit", "largest_radius"]

#: Most pixels across a point drawn as a sprite (its square, one pixel of margin included).
SPRITE_PIXELS = 64
#: Most radius over depth of a sphere drawn as a sprite (the bound of :func:`sprite_limit`
#: holds below it).
_MOST_ANGLE = 0.1


def sprite_scales(nearest_depth, copy_scale, projection):
    """
    What :func:`sprite_limit` weighs a record's spheres by: under a perspective projection the
    view units per Å of its copy over the nearest depth its spheres' centres may reach
    (view units; inf where that is not ahead of the camera), under an orthographic one the
    view units per Å.

    Parameters
    ----------
    nearest_depth, copy_scale : ndarray, shape=(n,)
    projection : ndarray, shape=(4, 4)
        View to clip.
    """
    copy_scale = np.asarray(copy_scale, np.float64)
    if projection[3, 3] != 0:
        return copy_scale
    nearest_depth = np.asarray(nearest_depth, np.float64)
    return np.where(nearest_depth > 0, copy_scale / np.where(nearest_depth > 0,
                                                             nearest_depth, 1.0), np.inf)


def sprite_limit(projection, width, height):
    """
    The most that a run's largest sphere radius (Å) times its largest
    :func:`sprite_scales` may be for its points to be drawn as sprites: for each of them to
    be at most :data:`SPRITE_PIXELS` across.

    Under a perspective projection a sphere of radius r at depth d and x / d = a covers
    2 q sqrt(a² + 1 - q²) / (1 - q²) of x / d (q = r / d), at most 2 q sqrt(1 + A²) / (1 - q²)
    where A bounds |a| over the spheres whose rectangle reaches the screen (those drawn);
    the limit is the q where that, in pixels, is SPRITE_PIXELS less its pixel of margin.

    Parameters
    ----------
    projection : ndarray, shape=(4, 4)
        View to clip.
    width, height : int
        Pixels of the targets.
    """
    p = np.asarray(projection, np.float64)
    most_pixels = SPRITE_PIXELS - 1
    axes = ((p[0, 0], p[0, 2], width), (p[1, 1], p[1, 2], height))
    if p[3, 3] != 0:  # orthographic: 2 r focal across in clip units
        return most_pixels / max(focal * pixels for focal, _, pixels in axes)
    reach = _MOST_ANGLE / (1 - _MOST_ANGLE ** 2)
    rate = 0.0  # pixels per unit of q, at most (near q = 0)
    for focal, shift, pixels in axes:
        # a sphere reaching the screen: |a| - q sqrt(1 + a²) / (1 - q²) <= the screen's edge
        most = (((1 + abs(shift)) / focal) + reach) / (1 - reach)
        rate = max(rate, focal * pixels * math.sqrt(1 + most ** 2))
    # rate q / (1 - q²) = most_pixels
    q = (-rate + math.sqrt(rate ** 2 + 4 * most_pixels ** 2)) / (2 * most_pixels)
    return min(q, _MOST_ANGLE)


def largest_radius(points):
    """The largest radius (Å) of packed points (uint32, (n, 4); 0 for none)."""
    return float(unpack_points(points)[1].max(initial=0.0)) if len(points) else 0.0
