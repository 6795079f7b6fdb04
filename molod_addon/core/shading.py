"""
How the spheres are lit (``shaders/lib/shading.glsl`` gets these numbers as defines), and the
same light on the CPU, so that tests and benchmarks can say what a pixel should show.

A sphere is lit by Lambert with an ambient floor plus a rim light. Seen from far enough that
the atoms a sphere stands for are smaller than a pixel, a pixel averages that light over their
discs: the shaders move the normal towards its mean over a disc by the share of an atom's disc
one pixel covers (:func:`footprint_share`), so a coarse point shows the mean light of its
atoms rather than the light and shade of one large sphere (on 1sva, 0.06-0.14 SSIM nearer the
converged picture where Auto draws levels 1 and 2: docs/benchmarks.md, "Coarse levels where
Auto draws them"). Pure numpy: no ``bpy``, no ``gpu``.
"""

import numpy as np

__all__ = ["LIGHT_DIRECTION", "AMBIENT", "DIFFUSE", "RIM", "ATOM_RADIUS_ANGSTROM",
           "footprint_share", "shade", "shading_defines"]

#: Towards the light, in view space (unit length).
LIGHT_DIRECTION = np.array([-0.35, 0.45, 1.0]) / np.linalg.norm([-0.35, 0.45, 1.0])
#: Light = colour * (AMBIENT + DIFFUSE * Lambert) + RIM * (1 - n.v)^3.
AMBIENT, DIFFUSE, RIM = 0.3, 0.7, 0.12
#: The radius (Å) the shaders take the atoms of a coarse point to have (carbon's van der Waals
#: radius); an atom's own sphere uses its own radius.
ATOM_RADIUS_ANGSTROM = 1.7
#: The mean of (1 - n.v)^3 over a sphere's disc: 2 B(2, 4).
_RIM_DISC_MEAN = 0.1


def footprint_share(atom_px):
    """
    The share of an atom's disc that one pixel covers: 1 / (π r²) for an atom of `atom_px`
    pixels' radius, at most 1 (the whole disc lies within one pixel).

    Parameters
    ----------
    atom_px : float or ndarray
        Projected radius of the atoms, pixels.

    Returns
    -------
    float or ndarray
        In 0..1; how far the shaders move a normal towards its mean over a disc.
    """
    atom_px = np.asarray(atom_px, np.float64)
    return np.minimum(1.0, 1.0 / (np.pi * np.maximum(atom_px, 1e-12) ** 2))


def shade(colour, normal, view=(0.0, 0.0, 1.0), atom_px=np.inf):
    """
    The light of a sphere point as ``shade_footprint`` in ``shaders/lib/shading.glsl`` gives
    it (linear RGB).

    Parameters
    ----------
    colour : array_like, shape=(..., 3)
        Linear RGB.
    normal : array_like, shape=(..., 3)
        Unit normals in view space.
    view : array_like, shape=(3,)
        Unit vector towards the viewer.
    atom_px : float or ndarray
        Projected radius of the atoms the sphere stands for, pixels (inf: no averaging).

    Returns
    -------
    ndarray, shape=(..., 3)
    """
    colour, normal = np.asarray(colour, np.float64), np.asarray(normal, np.float64)
    view = np.asarray(view, np.float64)
    share = np.asarray(footprint_share(atom_px))[..., None]
    mean_normal = normal + share * (view * (2.0 / 3.0) - normal)
    lambert = np.maximum(mean_normal @ LIGHT_DIRECTION, 0.0)[..., None]
    rim = np.clip(1.0 - normal @ view, 0.0, 1.0)[..., None] ** 3
    rim = rim + share * (_RIM_DISC_MEAN - rim)
    return colour * (AMBIENT + DIFFUSE * lambert) + RIM * rim


def shading_defines():
    """The GLSL defines of the light (``shaders/lib/shading.glsl``)."""
    x, y, z = (f"{value:.9g}" for value in LIGHT_DIRECTION)
    return {"LIGHT_DIRECTION": f"vec3({x}, {y}, {z})", "LIGHT_AMBIENT": f"{AMBIENT:g}",
            "LIGHT_DIFFUSE": f"{DIFFUSE:g}", "LIGHT_RIM": f"{RIM:g}",
            "RIM_DISC_MEAN": f"{_RIM_DISC_MEAN:g}", "ATOM_RADIUS": f"{ATOM_RADIUS_ANGSTROM:g}"}
