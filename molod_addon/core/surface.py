"""
The Gaussian molecular surface of a set of spheres (Bruckner 2019; thesis Nowak 2020, §4.3)
and an exact reference ray-caster for it, to check the GPU's surface against.

Every point i (centre cᵢ, radius rᵢ in Å, weight wᵢ ≥ 1) adds a Gaussian to the density

    ρ(x) = Σᵢ wᵢ · exp(−s · ‖x − cᵢ‖² / rᵢ²)

and the surface is the iso-surface ρ = e^(−s). A point of weight 1 alone is exactly its
sphere, for every sharpness s > 0; larger s blends neighbouring spheres less. A point's
*influence sphere* (:func:`influence_radius`) is where it adds at least 1/N of the iso-value.
As on the GPU, a ray sees only the points whose influence sphere it crosses, and looks for
the surface only inside those spheres.

The ray-caster (:func:`trace_surface`) is meant for a few thousand points and up to about
256 × 256 rays; it is written for being right, not for speed. :func:`camera_rays` makes the
rays a fragment shader casts, :func:`two_sphere_axis_crossings` gives the analytic surface of
two spheres to test against.

Pure numpy: no ``bpy``, no ``gpu``.
"""

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["INFLUENCE_N", "DEFAULT_SHARPNESS", "SURFACE_ERROR_SCALE", "MARCH_STEP",
           "influence_radius", "density", "density_gradient",
           "CameraRays", "camera_rays", "SurfaceHits", "trace_surface", "AxisCrossings",
           "two_sphere_axis_crossings"]

#: A point's influence sphere is where it adds at least 1/INFLUENCE_N of the iso-value.
INFLUENCE_N = 32
#: The sharpness whose surface is closest to the solvent-excluded surface (probe 1.4 Å): the
#: mean depth error against it is smallest here on 1f2n and 1cd3 (``make bench-surface``,
#: ``surface_ses.csv``); lower fills pockets the probe enters, higher follows the spheres.
DEFAULT_SHARPNESS = 1.5
#: Auto's error budget counts a coarse level's recorded error (the Hausdorff distance between
#: its spheres and its atoms) this many times for the surface: the coarse surface fills
#: pockets that the level-0 surface shows, deeper than that distance. At 2.5 times the
#: distance, 95 % of the level-0 surface lies within the budget at every level and sharpness
#: measured (at most 2.25 times, at level 1 and s = 1.5; ``surface_kernels.csv``).
SURFACE_ERROR_SCALE = 2.5
#: The march step of :func:`trace_surface`, in units of r / sqrt(s) of the smallest radius r
#: among a ray's points (see there).
MARCH_STEP = 0.05
# the largest temporary array a function here builds, in bytes
_CHUNK_BYTES = 48 * 2**20


def influence_radius(radius, sharpness, weight=1.0, n=INFLUENCE_N):
    """
    Radius beyond which a point adds less than 1/`n` of the iso-value e^(−s):
    ``w · exp(−s d² / r²) < e^(−s) / n  ⇔  d > r · sqrt(1 + ln(n · w) / s)``.

    Parameters
    ----------
    radius : float or ndarray, Å
    sharpness : float
        s, typically 0.5 – 16.
    weight : float or ndarray
        w ≥ 1.
    n : float

    Returns
    -------
    float or ndarray, Å
        Broadcast of `radius` and `weight`.
    """
    radius = np.asarray(radius, np.float64)
    return radius * np.sqrt(1.0 + np.log(n * np.asarray(weight, np.float64)) / sharpness)


def _points(centres, radii, weights):
    centres = np.asarray(centres, np.float64).reshape(-1, 3)
    radii = np.broadcast_to(np.asarray(radii, np.float64), len(centres))
    weights = np.ones(len(centres)) if weights is None else np.broadcast_to(
        np.asarray(weights, np.float64), len(centres))
    return centres, radii, weights


def _terms(points, centres, radii, sharpness, weights):
    """Each point's Gaussian at each position: shapes (k, n) and the offsets (k, n, 3)."""
    offset = points[:, None, :] - centres[None]
    exponent = -sharpness * np.einsum("knj,knj->kn", offset, offset) / radii**2
    return weights * np.exp(exponent), offset


def _chunks(k, n, per_entry):
    """Slices of k rows such that k × n × per_entry bytes stay within _CHUNK_BYTES."""
    rows = max(1, _CHUNK_BYTES // max(1, n * per_entry))
    return [slice(start, start + rows) for start in range(0, k, rows)]


def density(points, centres, radii, sharpness, weights=None):
    """
    The density ρ summed over all points (no influence cut-off).

    Parameters
    ----------
    points : ndarray, shape=(k, 3), Å
        Where to evaluate.
    centres : ndarray, shape=(n, 3), Å
    radii : ndarray, shape=(n,) or scalar, Å
    sharpness : float
    weights : ndarray, shape=(n,), optional
        Default 1.

    Returns
    -------
    ndarray, shape=(k,)
        ρ, dimensionless; the surface is where it equals ``exp(-sharpness)``.
    """
    points = np.asarray(points, np.float64).reshape(-1, 3)
    centres, radii, weights = _points(centres, radii, weights)
    out = np.empty(len(points))
    for rows in _chunks(len(points), len(centres), 8 * 5):
        out[rows] = _terms(points[rows], centres, radii, sharpness, weights)[0].sum(1)
    return out


def density_gradient(points, centres, radii, sharpness, weights=None):
    """
    ∇ρ, summed over all points; ``-∇ρ`` points out of the surface.

    Parameters are those of :func:`density`.

    Returns
    -------
    ndarray, shape=(k, 3), 1/Å
    """
    points = np.asarray(points, np.float64).reshape(-1, 3)
    centres, radii, weights = _points(centres, radii, weights)
    out = np.empty((len(points), 3))
    for rows in _chunks(len(points), len(centres), 8 * 5):
        term, offset = _terms(points[rows], centres, radii, sharpness, weights)
        # d/dx exp(−s‖x − c‖²/r²) = −2s/r² (x − c) · exp(…)
        out[rows] = np.einsum("kn,knj->kj", term * (-2 * sharpness / radii**2), offset)
    return out


class CameraRays(NamedTuple):
    """
    The rays of :func:`camera_rays`, one per pixel; row 0 is the bottom row.

    Attributes
    ----------
    origin : ndarray, shape=(h, w, 3), Å
        World-space start of each ray, on the near plane.
    direction : ndarray, shape=(h, w, 3)
        World-space unit direction.
    view_z : ndarray, shape=(h, w)
        View-space z of `origin` (negative in front of the camera).
    view_dz : ndarray, shape=(h, w)
        View-space z of `direction` (view space is ``view @ world``).

    The point ``origin + t · direction`` lies in view space at ``origin_v + t · direction_v``;
    its view depth (distance in front of the camera along the viewing axis) is
    ``-(view_z + t · view_dz)``, which :meth:`depth` computes.
    """

    origin: np.ndarray
    direction: np.ndarray
    view_z: np.ndarray
    view_dz: np.ndarray

    def depth(self, t):
        """View depth (view units, > 0 in front of the camera) at ray parameter t (Å)."""
        return -(self.view_z + np.asarray(t) * self.view_dz)


def camera_rays(view, projection, width, height):
    """
    The ray a fragment shader casts through each pixel centre, perspective or orthographic.

    As in the shader, the pixel centre (gl_FragCoord, row 0 at the bottom, centres at +0.5)
    becomes ``ndc = centre / size · 2 − 1``; the ray runs from the near-plane point
    ``inv(projection) @ (ndc, −1, 1)`` towards the far-plane point ``inv(projection) @ (ndc,
    1, 1)`` (both divided by w) in view space, then to world space through ``inv(view)``.

    Parameters
    ----------
    view : ndarray, shape=(4, 4)
        World to view space (row-major, column vectors, OpenGL: the camera looks down −z).
    projection : ndarray, shape=(4, 4)
        View to clip space.
    width, height : int
        Pixels.

    Returns
    -------
    CameraRays
        Origins and unit directions (h, w, 3) in world space, and the view-space z of both
        so that a ray parameter becomes view depth.
    """
    view = np.asarray(view, np.float64)
    inv_projection = np.linalg.inv(np.asarray(projection, np.float64))
    inv_view = np.linalg.inv(view)
    row, col = np.mgrid[0:height, 0:width]
    x = (col + 0.5) / width * 2 - 1
    y = (row + 0.5) / height * 2 - 1

    def unproject(z):
        clip = np.stack([x, y, np.full_like(x, z), np.ones_like(x)], axis=-1)
        point = clip @ inv_projection.T
        return point[..., :3] / point[..., 3:]

    near, far = unproject(-1.0), unproject(1.0)
    direction_v = far - near
    direction_v /= np.linalg.norm(direction_v, axis=-1, keepdims=True)
    origin = near @ inv_view[:3, :3].T + inv_view[:3, 3]
    direction = direction_v @ inv_view[:3, :3].T
    # a view with scale would leave the world direction non-unit; t is to be in world Å
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    return CameraRays(origin, direction, near[..., 2], direction @ view[2, :3])


@dataclass(frozen=True)
class SurfaceHits:
    """
    Where rays meet the surface; the leading shape (h, w) is that of the rays.

    Attributes
    ----------
    t : ndarray, shape=(h, w), Å
        Distance along the ray to the first crossing; inf where the ray misses.
    hit : ndarray, dtype=bool, shape=(h, w)
    position : ndarray, shape=(h, w, 3), Å
        World-space hit point; nan where the ray misses.
    normal : ndarray, shape=(h, w, 3)
        Outward unit normal ``−∇ρ / ‖∇ρ‖``; zero where the ray misses.
    colour : ndarray, shape=(h, w, k) or None
        Density-weighted mean of the points' colours; zero where the ray misses. None when
        no colours were given.
    """

    t: np.ndarray
    hit: np.ndarray
    position: np.ndarray
    normal: np.ndarray
    colour: np.ndarray | None


class _Contributors(NamedTuple):
    """The points a batch of rays cross the influence spheres of, in 1D along each ray,
    padded to the most per ray (m rays, K slots; padding has amplitude −inf)."""

    point: np.ndarray      # (m, K) index of the point (0 for padding)
    valid: np.ndarray      # (m, K)
    closest: np.ndarray    # (m, K) ray parameter of closest approach to the centre, Å
    amplitude: np.ndarray  # (m, K) ln(w) − s q²/r² + s: log of the term at closest approach,
    #                        relative to the iso-value (q = distance of the ray to the centre)
    rate: np.ndarray       # (m, K) s / r², 1/Å²
    enter: np.ndarray      # (m, K) influence interval along the ray, Å (+inf for padding)
    leave: np.ndarray      # (m, K) (−inf for padding)


def _contributors(origin, direction, centres, radii, weights, sharpness, n, t_max):
    """The points whose influence sphere each ray crosses at some t in [0, t_max]."""
    reach2 = influence_radius(radii, sharpness, weights, n) ** 2
    closest = direction @ centres.T - np.einsum("ij,ij->i", direction, origin)[:, None]
    to_centre2 = ((centres**2).sum(1)[None] - 2 * origin @ centres.T
                  + (origin**2).sum(1)[:, None])
    miss2 = np.maximum(to_centre2 - closest**2, 0.0)  # squared distance of ray and centre
    inside2 = reach2[None] - miss2
    half = np.sqrt(np.maximum(inside2, 0.0))
    crosses = (inside2 > 0) & (closest + half >= 0) & (closest - half <= t_max)
    count = crosses.sum(1)
    ray, point = np.nonzero(crosses)  # row-major: each ray's points are consecutive
    slot = np.arange(len(ray)) - np.repeat(np.cumsum(count) - count, count)
    shape = (len(origin), int(count.max(initial=0)))

    def padded(values, fill):
        out = np.full(shape, fill, dtype=np.asarray(values).dtype)
        out[ray, slot] = values
        return out

    rate = sharpness / radii**2
    return _Contributors(
        padded(point, 0), padded(np.ones(len(ray), bool), False),
        padded(closest[ray, point], 0.0),
        padded(np.log(weights[point]) - rate[point] * miss2[ray, point] + sharpness, -np.inf),
        padded(rate[point], 0.0), padded(closest[ray, point] - half[ray, point], np.inf),
        padded(closest[ray, point] + half[ray, point], -np.inf))


def _excess(c, rays, t):
    """ρ / e^(−s) − 1 along rays `rays` (indices into `c`) at parameters t (len(rays), B),
    from the rays' own points only, and −1 where t lies outside all their influence
    intervals (where, as on the GPU, no surface is looked for)."""
    along = t[:, :, None] - c.closest[rays][:, None, :]
    log_term = c.amplitude[rays][:, None, :] - c.rate[rays][:, None, :] * along**2
    ratio = np.exp(log_term).sum(-1)
    t3 = t[:, :, None]
    inside = ((t3 >= c.enter[rays][:, None, :]) & (t3 <= c.leave[rays][:, None, :])).any(-1)
    return np.where(inside, ratio - 1.0, -1.0)


def _march(c, start, stop, step):
    """
    First sample at or above the iso-value along each ray, in blocks of samples.

    Returns the bracket (t, excess) before and at that sample, and whether that sample was
    the first one (the ray starts on or inside the surface). Rays without one get t = inf.
    """
    m, width = c.point.shape
    low, high = np.full(m, np.nan), np.full(m, np.inf)
    g_low, g_high = np.full(m, -1.0), np.full(m, np.nan)
    at_start = np.zeros(m, bool)
    active = np.flatnonzero(start <= stop)
    previous_t, previous_g = start.copy(), np.full(m, -1.0)
    first, block = 0, 16
    while active.size:
        # most rays meet the surface within a few steps: small blocks first, then larger
        cap = _CHUNK_BYTES // (8 * 4 * active.size * max(width, 1))
        size = int(np.clip(min(block, cap), 2, 1024))
        index = first + np.arange(size)
        # the last sample of each ray is its stop, so no stretch at the end goes unsampled
        t = np.minimum(start[active, None] + index * step[active, None], stop[active, None])
        g = _excess(c, active, t)
        above = g >= 0
        found = above.any(1)
        k = above.argmax(1)[found]
        rays = active[found]
        rows = np.flatnonzero(found)
        high[rays], g_high[rays] = t[rows, k], g[rows, k]
        before = k - 1
        low[rays] = np.where(k > 0, t[rows, np.maximum(before, 0)], previous_t[rays])
        g_low[rays] = np.where(k > 0, g[rows, np.maximum(before, 0)], previous_g[rays])
        at_start[rays] = (k == 0) & (first == 0)
        previous_t[active], previous_g[active] = t[:, -1], g[:, -1]
        active = active[~found & (t[:, -1] < stop[active])]
        first += size
        block *= 2
    return low, high, g_low, g_high, at_start


def _bisect(c, rays, low, high, g_low, g_high, tolerance):
    """Bisection of each bracket [low, high] (excess < 0 at low, ≥ 0 at high) down to
    `tolerance` Å, then linear interpolation inside the last bracket."""
    width = np.max(high - low, initial=0.0)
    for _ in range(int(np.ceil(np.log2(max(width / tolerance, 1.0))))):
        middle = 0.5 * (low + high)
        g = _excess(c, rays, middle[:, None])[:, 0]
        up = g >= 0
        high, g_high = np.where(up, middle, high), np.where(up, g, g_high)
        low, g_low = np.where(up, low, middle), np.where(up, g_low, g)
    # the secant's error is O(tolerance²) where ρ is smooth: ρ at the hit meets the
    # iso-value far more closely than the bracket's width alone would give
    t = low - g_low * (high - low) / (g_high - g_low)
    return np.clip(t, low, high)


def _shade(c, rays, position, centres, weights, colours):
    """Outward normals and density-weighted colours at hit points (len(rays), 3), from the
    rays' own points."""
    point = c.point[rays]
    offset = position[:, None, :] - centres[point]
    rate = c.rate[rays]
    term = np.where(c.valid[rays], weights[point] * np.exp(
        -rate * np.einsum("mkj,mkj->mk", offset, offset)), 0.0)
    # −∇ρ = Σ 2 s/r² (x − c) · term: outward where ρ falls
    outward = np.einsum("mk,mkj->mj", term * 2 * rate, offset)
    length = np.linalg.norm(outward, axis=1, keepdims=True)
    normal = np.divide(outward, length, out=np.zeros_like(outward), where=length > 0)
    if colours is None:
        return normal, None
    return normal, np.einsum("mk,mkc->mc", term, colours[point]) / term.sum(1)[:, None]


def trace_surface(origins, directions, centres, radii, sharpness, weights=None, colours=None,
                  n=INFLUENCE_N, t_max=None, tolerance=1e-4):
    """
    The exact reference ray-caster of the Gaussian surface: the first t ≥ 0 where the density
    along each ray reaches e^(−s) from below.

    As on the GPU, a ray sees only the points whose influence sphere
    (:func:`influence_radius` with `n`) it crosses between t = 0 and `t_max`; ρ along it is
    the sum of those points' whole Gaussians, and the surface is looked for only inside their
    influence intervals. Outside all of them each of the ray's K points adds less than 1/n of
    the iso-value, so nothing is lost unless K ≥ n overlap there (ignored, as on the GPU).
    The points the ray does not cross add up to 1/n of the iso-value each, so the full
    :func:`density` at a hit can exceed e^(−s) by that much.

    Inside the intervals the ray is sampled at a fixed step of ``MARCH_STEP · r / sqrt(s)``,
    r the smallest radius among the ray's points, and the first sample at or above the
    iso-value is refined by bisection to `tolerance`. Why this step (an argument, not a
    bound): every point's own sphere (radius r·sqrt(1 + ln(w)/s) ≥ r) lies inside the
    surface, because all terms are positive, and the density along a ray changes on the
    length scale of the Gaussians' width r / sqrt(2s), which is also the scale of the blends
    between neighbours; a step of 0.05 r / sqrt(s), 0.07 of that width, samples every stretch
    of the ray inside the surface except those shorter than one step. Those are rays grazing
    the surface: for a sphere, rays passing within ``step² / (8 r)`` = 3·10⁻⁴ r / s of its
    silhouette (1·10⁻³ Å for r = 1.7 Å at s = 0.5). A ray that enters and leaves within one
    step before a later crossing is the same case. The step shrinks with s because sharper
    blends have tighter creases.

    A ray whose first sample is already on or inside the surface reports that sample: t = 0
    where the ray starts inside (the near plane cuts the surface, as on the GPU), else the
    entry into its first influence sphere (only where K ≥ n tails overlap outside it).

    Parameters
    ----------
    origins : ndarray, shape=(h, w, 3) or (..., 3), Å
    directions : ndarray, shape like `origins`
        Normalised here; t is in Å along the unit direction.
    centres : ndarray, shape=(n, 3), Å
    radii : ndarray, shape=(n,) or scalar, Å
    sharpness : float
        s > 0.
    weights : ndarray, shape=(n,), optional
        w ≥ 1; default 1.
    colours : ndarray, shape=(n, k), optional
        Any k channels (e.g. RGB or RGBA), mixed linearly.
    n : float
        The influence cut-off, see :func:`influence_radius`.
    t_max : float, optional, Å
        The ray's end (e.g. the far plane); default no end.
    tolerance : float, Å
        Width of the final bracket around the crossing: the returned t is within it of the
        exact crossing of the sampled stretch.

    Returns
    -------
    SurfaceHits
    """
    origins = np.asarray(origins, np.float64)
    shape = origins.shape[:-1]
    origin = origins.reshape(-1, 3)
    direction = np.asarray(directions, np.float64).reshape(-1, 3)
    direction = direction / np.linalg.norm(direction, axis=1, keepdims=True)
    centres, radii, weights = _points(centres, radii, weights)
    colours = None if colours is None else np.asarray(colours, np.float64).reshape(
        len(centres), -1)
    t_max = np.inf if t_max is None else float(t_max)
    # relative to the points' mean, for accurate ray-to-centre distances far from the origin
    shift = centres.mean(0) if len(centres) else np.zeros(3)
    centres, origin = centres - shift, origin - shift

    m = len(origin)
    t = np.full(m, np.inf)
    normal = np.zeros((m, 3))
    colour = None if colours is None else np.zeros((m, colours.shape[1]))
    # _contributors keeps about six (rays × points) float arrays
    for rows in _chunks(m, len(centres), 8 * 6):
        o, d = origin[rows], direction[rows]
        c = _contributors(o, d, centres, radii, weights, sharpness, n, t_max)
        smallest = np.where(c.valid, radii[c.point], np.inf).min(1, initial=np.inf)
        step = MARCH_STEP * smallest / np.sqrt(sharpness)
        start = np.maximum(c.enter.min(1, initial=np.inf), 0.0)
        stop = np.minimum(c.leave.max(1, initial=-np.inf), t_max)
        low, high, g_low, g_high, at_start = _march(c, start, stop, step)
        rays = np.flatnonzero(np.isfinite(high))
        if not rays.size:
            continue
        t_ray = high[rays].copy()
        refine = ~at_start[rays]
        t_ray[refine] = _bisect(c, rays[refine], low[rays[refine]], high[rays[refine]],
                                g_low[rays[refine]], g_high[rays[refine]], tolerance)
        position = o[rays] + t_ray[:, None] * d[rays]
        normal_ray, colour_ray = _shade(c, rays, position, centres, weights, colours)
        index = np.arange(m)[rows][rays]
        t[index], normal[index] = t_ray, normal_ray
        if colour is not None:
            colour[index] = colour_ray
    hit = np.isfinite(t)
    ahead = np.where(hit, t, 0.0)[:, None] * direction
    position = np.where(hit[:, None], origin + ahead + shift, np.nan)
    return SurfaceHits(t.reshape(shape), hit.reshape(shape), position.reshape(*shape, 3),
                       normal.reshape(*shape, 3),
                       None if colour is None else colour.reshape(*shape, -1))


class AxisCrossings(NamedTuple):
    """
    Where the surface of two equal spheres crosses the axis through their centres.

    Attributes
    ----------
    outer : ndarray, Å
        The crossing beyond each centre: the surface's extent along the axis from the
        midpoint.
    inner : ndarray, Å
        The crossing between the midpoint and a centre where the surface is split; nan where
        it is connected.
    connected : ndarray, dtype=bool
        Whether ρ at the midpoint reaches the iso-value (one blob, not two).
    """

    outer: np.ndarray
    inner: np.ndarray
    connected: np.ndarray


def two_sphere_axis_crossings(distance, radius, sharpness):
    """
    The analytic iso-crossings on the x axis of two unit-weight Gaussians of radius r at
    x = ±d/2: the roots x ≥ 0 of

        g(x) = exp(−s(x − d/2)²/r²) + exp(−s(x + d/2)²/r²) − e^(−s).

    Beyond the centre (x ≥ d/2) both terms fall, so g falls from g(d/2) > 0 and has one root
    there, below ``d/2 + r·sqrt(1 + ln 2 / s)`` (where the nearer term alone is half the
    iso-value): the outer crossing. Between the midpoint and the centre the sum of two equal
    Gaussians has at most one maximum and g(d/2) > 0, so when g(0) < 0 (split) there is
    exactly one root in (0, d/2): the inner crossing. Both are found by bisection to float64
    resolution, elementwise.

    Parameters
    ----------
    distance : float or ndarray, Å
        d, between the centres.
    radius : float or ndarray, Å
    sharpness : float or ndarray

    Returns
    -------
    AxisCrossings
        Arrays of the broadcast shape of the arguments.
    """
    d, r, s = np.broadcast_arrays(*(np.asarray(v, np.float64) for v in
                                    (distance, radius, sharpness)))
    centre = d / 2

    def g(x):
        return (np.exp(-s * (x - centre)**2 / r**2) + np.exp(-s * (x + centre)**2 / r**2)
                - np.exp(-s))

    def bisect(low, high):  # g(low) > 0 >= g(high) (outer) or g(low) < 0 <= g(high) (inner)
        rising = g(high) > g(low)
        for _ in range(200):
            middle = 0.5 * (low + high)
            raise_low = (g(middle) > 0) != rising
            low, high = np.where(raise_low, middle, low), np.where(raise_low, high, middle)
        return 0.5 * (low + high)

    connected = g(np.zeros_like(d)) >= 0
    outer = bisect(centre, centre + r * np.sqrt(1 + np.log(2) / s))
    inner = np.where(connected, np.nan, bisect(np.zeros_like(d), centre))
    return AxisCrossings(outer, inner, connected)
