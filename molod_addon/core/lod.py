"""
Which level of detail each visible page is drawn at (thesis 4.2, and our screen-space mode).

A page's level is a float: its integer part ``L`` is the finer of the two levels the GPU holds
for the page, its fraction is how far the page has blended towards ``L + 1``. No ``bpy``, no
``gpu``.

Modes
-----
AUTO
    Per page, the coarsest level whose recorded error (the largest deviation of a sphere from
    its atoms) projects to at most ``error_pixels`` on screen at the page's nearest point. A
    page blends towards the next level only while that level's error is within the last
    quarter of the budget, so pages blend as the camera moves and a page stays exactly at a
    level until the next one nearly fits. This is how "model no more than a scene needs" is
    met.
MANUAL
    One render level (a float, at least the basic level) for every page.
DISTANCE
    Thesis eq. 4.1/4.2: pages whose nearest point lies beyond ``threshold + tolerance`` hold
    the next coarser pair; within the band ``threshold ± tolerance`` every point blends by its
    own distance, so the change is smooth across page boundaries.
FRAMERATE
    Thesis 4.2.2: one render level that drops one step when the mean frame rate of the last 64
    frames is below the target, at most once every 10 s; it never rises by itself.
"""

from collections import deque
from dataclasses import dataclass

import numpy as np

__all__ = ["MODES", "LodSettings", "FrameRateLevel", "page_levels", "auto_levels", "BLEND_START"]

MODES = ("AUTO", "MANUAL", "DISTANCE", "FRAMERATE")


@dataclass(frozen=True)
class LodSettings:
    """
    Attributes
    ----------
    mode : str
        One of :data:`MODES`.
    basic_level : int
        The finest level that may be drawn; it sets the size of the GPU page slots.
    render_level : float
        MANUAL: the level drawn (values below `basic_level` are raised to it).
    error_pixels : float
        AUTO: largest on-screen error of a level, in pixels.
    distance_threshold, distance_tolerance : float
        DISTANCE: in Å from the camera.
    target_fps : float
        FRAMERATE: frames per second below which detail drops.
    """

    mode: str = "AUTO"
    basic_level: int = 0
    render_level: float = 0.0
    error_pixels: float = 1.0
    distance_threshold: float = 500.0
    distance_tolerance: float = 100.0
    target_fps: float = 30.0

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"unknown LOD mode '{self.mode}' (choose from {', '.join(MODES)})")


def page_levels(settings, n_levels, near_distance, pixels_per_angstrom, error, framerate_level=0):
    """
    Level of each visible page.

    Parameters
    ----------
    settings : LodSettings
    n_levels : int
        Levels in the data set (the last is one sphere per page).
    near_distance : ndarray, shape=(n,)
        Distance in Å from the camera to the nearest point of each page (0 when the camera is
        inside its box).
    pixels_per_angstrom : ndarray, shape=(n,)
        On-screen pixels per Å at that distance.
    error : ndarray, shape=(n, n_levels)
        Recorded error of each level of each page, Å.
    framerate_level : int
        FRAMERATE: the level chosen by :class:`FrameRateLevel`.

    Returns
    -------
    ndarray, dtype=float64, shape=(n,)
        Between `basic_level` and ``n_levels - 1``.
    """
    n = len(near_distance)
    top = n_levels - 1
    basic = min(settings.basic_level, top)
    if settings.mode == "AUTO":
        level = auto_levels(error, pixels_per_angstrom, settings.error_pixels)
    elif settings.mode == "MANUAL":
        level = np.full(n, float(settings.render_level))
    elif settings.mode == "DISTANCE":
        beyond = near_distance > settings.distance_threshold + settings.distance_tolerance
        level = basic + beyond.astype(np.float64)
    else:
        level = np.full(n, float(framerate_level))
    return np.clip(level, basic, top)


#: AUTO: a page blends towards the next level once the budget exceeds this fraction of
#: that level's error. Blending starts to change the image at once (at 1M4X's full view a
#: blend of 0.1 towards level 1 lowers SSIM against level 0 from 1 to 0.86), so it starts late.
BLEND_START = 0.75


def auto_levels(error, pixels_per_angstrom, error_pixels):
    """
    Per page the coarsest level whose error stays within `error_pixels`, and the fraction
    towards the next level.

    Errors grow with the level. Blending a fraction f of the way from level L to L + 1 moves
    points by about ``e_L + f (e_{L+1} - e_L)``; f rises from 0 where the budget is
    ``max(e_L, BLEND_START e_{L+1})`` to 1 where it is ``e_{L+1}``, so the blended error
    stays within the budget.
    """
    allowed = error_pixels / np.maximum(pixels_per_angstrom, 1e-12)  # Å
    error = np.maximum.accumulate(np.asarray(error, dtype=np.float64), axis=1)
    within = error <= allowed[:, None]
    # levels are ordered by error, so those within the budget form a prefix
    finer = np.maximum(within.sum(axis=1) - 1, 0)
    top = error.shape[1] - 1
    coarser = np.minimum(finer + 1, top)
    rows = np.arange(len(error))
    e_coarse = error[rows, coarser]
    start = np.maximum(error[rows, finer], BLEND_START * e_coarse)
    span = e_coarse - start
    fraction = np.where(span > 0, (allowed - start) / np.where(span > 0, span, 1), 0.0)
    fraction = np.where(within[rows, finer], np.clip(fraction, 0.0, 0.999), 0.0)
    return finer + fraction


class FrameRateLevel:
    """
    The FRAMERATE mode's render level (thesis 4.2.2).

    Feed it each frame's duration; it drops the level by one when the mean rate of the last
    `window` frames is below the target and at least `hold` seconds have passed since its
    last change.
    """

    def __init__(self, basic_level=0, top_level=7, window=64, hold=10.0):
        self.level = basic_level
        self.top_level = top_level
        self.hold = hold
        self._durations = deque(maxlen=window)
        self._changed_at = None

    def update(self, frame_seconds, now, target_fps):
        """Record a frame; returns the level to draw the next frame at."""
        self._durations.append(frame_seconds)
        if self._changed_at is None:
            self._changed_at = now
        full = len(self._durations) == self._durations.maxlen
        mean_fps = len(self._durations) / max(sum(self._durations), 1e-9)
        if (full and mean_fps < target_fps and now - self._changed_at >= self.hold
                and self.level < self.top_level):
            self.level += 1
            self._changed_at = now
            self._durations.clear()
        return self.level
