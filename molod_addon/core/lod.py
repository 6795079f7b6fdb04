"""
Which level of detail each visible page is drawn at (thesis 4.2, and our screen-space mode).

A page's level is a float: its integer part ``L`` is the finer of the two levels the GPU holds
for the page, its fraction is how far the page has blended towards ``L + 1``. No ``bpy``, no
``gpu``.

Modes
-----
AUTO
    Per page, the coarsest level whose error (:func:`level_errors`: three times the mean
    displacement of its atoms from their spheres' centres, calibrated against converged
    pictures; the largest deviation of a sphere from its atoms in files built before the
    displacement was stored) projects to at most ``error_pixels`` on screen at the page's
    nearest point. A page blends towards the next level only while that level's error is
    within the last quarter of the budget, so pages blend as the camera moves and a page
    stays exactly at a level until the next one nearly fits. This is how "model no more than
    a scene needs" is met.
MANUAL
    One render level (a float, at least the basic level) for every page.
DISTANCE
    Thesis eq. 4.1/4.2: pages whose nearest point lies beyond ``threshold + tolerance`` hold
    the next coarser pair; within the band ``threshold ± tolerance`` every point blends by its
    own distance, so the change is smooth across page boundaries.
FRAMERATE
    Thesis 4.2.2: one render level that drops one step when the frame rate is below the
    target, at most once every 10 s after a drop; it never rises by itself, and never drops
    below a floor (the coarsest level the user allows: where frames stay below the target
    there, the target is out of reach, and the panel says so). The rate is that of molod's
    own frames (their median time over the last second of drawing, at least 5 frames; the
    thesis averages its last 64 frames), and the first drop comes as soon as it is measured;
    see :class:`FrameRateLevel`.
"""

import math
from collections import deque
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .settings import setting

__all__ = ["MODES", "LodSettings", "FrameRateLevel", "FrameRateState", "page_levels",
           "auto_levels", "level_errors", "DISPLACEMENT_ERROR_SCALE", "BLEND_START",
           "FRAME_WINDOW_SECONDS", "FRAME_WINDOW_FRAMES",
           "FRAME_HOLD_SECONDS", "FRAME_WINDOW_MAX_SECONDS", "FRAME_CONFIDENCE"]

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
    framerate_floor : int
        FRAMERATE: the coarsest level it may drop to (raised to `basic_level`).
    """

    mode: str = "AUTO"
    basic_level: int = 0
    render_level: float = 0.0
    error_pixels: float = 1.0
    distance_threshold: float = 500.0
    distance_tolerance: float = 100.0
    target_fps: float = 30.0
    framerate_floor: int = setting("framerate_floor").default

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
    else:  # (a floor set finer than the level dropped to holds at once)
        level = np.full(n, float(min(framerate_level, max(settings.framerate_floor, basic))))
    return np.clip(level, basic, top)


#: AUTO counts a level's mean displacement (the mean distance of its atoms from their
#: sphere's centre, Å) this many times as its error. Measured (``make bench-levels``,
#: docs/benchmarks.md "Coarse levels where Auto draws them"): seen from ever farther, level 1
#: comes within 0.01 SSIM of level 0 against the converged picture (near the molecule) where
#: its mean displacement projects to 0.34 px (1sva) and 0.43 px (4V5A), so at 1 px Auto takes
#: it at 0.33 px; levels 2-4 become as close at 0.63-2.5 px, so they are taken later than they
#: could be. ``error_max`` predicts the picture about as well (rank correlation 0.748 against
#: 0.751) but put level 1's switch at 1.16-1.66 px and took the coarser ones at 2.5-8.9 times
#: the distance where they become as close.
DISPLACEMENT_ERROR_SCALE = 3.0


def level_errors(error_max, displacement=None):
    """
    The error AUTO counts for each page and level.

    Parameters
    ----------
    error_max : ndarray, shape=(n_pages, n_levels)
        The largest deviation of each level's spheres from their atoms (the Hausdorff bound
        of :mod:`preprocess.levels`), Å.
    displacement : ndarray, shape=(n_pages, n_levels), optional
        The mean distance of each level's atoms from their sphere's centre, Å; files built
        before molod preprocess 0.5 do not have it.

    Returns
    -------
    ndarray, dtype=float32, shape=(n_pages, n_levels)
        :data:`DISPLACEMENT_ERROR_SCALE` times `displacement`, or `error_max` without it (so
        that older files draw as they did), Å.
    """
    if displacement is None:
        return np.asarray(error_max, np.float32)
    return (DISPLACEMENT_ERROR_SCALE * np.asarray(displacement, np.float64)).astype(np.float32)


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


#: FRAMERATE: the rate is measured over the frames of the last this many seconds ...
FRAME_WINDOW_SECONDS = 1.0
#: ... and at least this many frames (however long they take), by their median time.
FRAME_WINDOW_FRAMES = 5
#: FRAMERATE: the level changes at most once in this many seconds (thesis 4.2.2).
FRAME_HOLD_SECONDS = 10.0
#: FRAMERATE: a rate that its window cannot tell from the target is measured over twice the
#: window, and again, up to this many seconds; then its median decides.
FRAME_WINDOW_MAX_SECONDS = 4.0
#: FRAMERATE: how many standard errors of its median a rate must lie from the target to
#: decide on a shorter window (2: a noisy rate 20 % above the target is not taken for one
#: below it).
FRAME_CONFIDENCE = 2.0


class FrameRateLevel:
    """
    The FRAMERATE mode's render level (thesis 4.2.2).

    Feed it each frame's duration; it drops the level by one when the rate of its window is
    below the target (down to the floor `update` is given, at most `top_level`), the first
    time at once and later when at least `hold` seconds have passed since its last change
    (the thesis' wait for the rate to settle after one). The
    window is the frames drawn in the last `window_seconds`, and at least
    `min_frames` of them; it is full once it holds `min_frames` and has measured for
    `window_seconds` since the last change, and it starts empty after a change, so each
    level is judged by its own frames. The rate is one over the median frame time, so that
    the one slow frame that uploads a new level's pages does not count as a slow level.
    Noisy frame times (a shared machine, a busy CPU) make the median of one window scatter:
    the mode decides only when the rate lies :data:`FRAME_CONFIDENCE` standard errors from
    the target, and otherwise measures over twice the window, up to
    :data:`FRAME_WINDOW_MAX_SECONDS`, where the median decides; steady frames decide on the
    first window as before.

    Why a time window rather than the thesis' 64 frames: 64 frames are about a second at
    60 fps, but over a minute of continuous drawing where software OpenGL draws a frame in a
    second or two, so the mode seemed to do nothing. A second of frames, and no fewer than 5,
    decides within about a second on a GPU and within a few frames where frames are slow.
    Feed it a frame's own duration, not the time between frames: a 3D view draws only when
    something changes, and the idle time between two redraws is no slow frame.
    """

    def __init__(self, basic_level=0, top_level=7, window_seconds=FRAME_WINDOW_SECONDS,
                 min_frames=FRAME_WINDOW_FRAMES, hold=FRAME_HOLD_SECONDS,
                 max_window_seconds=FRAME_WINDOW_MAX_SECONDS):
        self.level = self.basic_level = basic_level
        self.top_level = top_level
        self.floor = top_level  # the coarsest level it may drop to (update's `floor`)
        self.window_seconds = window_seconds
        self.max_window_seconds = max(max_window_seconds, window_seconds)
        self.min_frames = min_frames
        self.hold = hold
        self._frames = deque()  # (time, duration) of the window's frames, oldest first
        self._changed_at = None  # the last change of level (None before the first)
        self._since = None  # when the window started measuring (the first frame or change)
        self._now = None  # the time of the last frame
        self._target = None  # the target of the last frame

    def update(self, frame_seconds, now, target_fps, floor=None):
        """Record a frame of `frame_seconds` at time `now` (seconds, monotonic); returns the
        level to draw the next frame at, never coarser than `floor` (an int; None: the top
        level), nor finer than the basic level."""
        self.floor = min(self.top_level, max(
            self.basic_level, self.top_level if floor is None else int(floor)))
        if self.level > self.floor:  # the floor is now finer: draw it, judged by its own frames
            self.level, self._since = self.floor, None
            self._frames.clear()
        self._frames.append((now, float(frame_seconds)))
        if self._since is None:
            self._since = now
        self._now, self._target = now, float(target_fps)
        while (len(self._frames) > self.min_frames
               and now - self._frames[0][0] > self.max_window_seconds):
            self._frames.popleft()
        state = self.state()
        if state.phase == "COARSER" and state.wait_seconds(now) <= 0:
            self.level += 1
            self._changed_at = self._since = now
            self._frames.clear()
        return self.level

    def state(self):
        """What the mode has measured and will do next, as of its last frame
        (:class:`FrameRateState`)."""
        measured = 0.0 if self._since is None else self._now - self._since
        fps, spread, verdict = self._judged(measured)
        return FrameRateState(
            level=self.level, top_level=self.top_level, floor=self.floor,
            target_fps=self._target, fps=fps, frames=len(self._frames),
            min_frames=self.min_frames, measured_seconds=measured,
            window_seconds=self.window_seconds, verdict=verdict, spread=spread,
            max_window_seconds=self.max_window_seconds,
            next_change=None if self._changed_at is None else self._changed_at + self.hold)

    def _judged(self, measured):
        """The rate, its uncertainty (as a factor's logarithm), and whether it is "ABOVE" or
        "BELOW" the target, "NEAR" it (within its noise) or still "UNSURE". The frames of
        the last window decide when there are enough of them and they tell the rate from the
        target; otherwise those of twice the window, and so on, up to the longest window (or
        the last `min_frames` frames, where fewer fall in a window), where a rate still within
        its noise of the target is "NEAR": met, not missed."""
        if not self._frames:
            return None, 0.0, "UNSURE"
        times = np.array([t for t, _ in self._frames])
        durations = np.array([d for _, d in self._frames])
        fps, spread = _median_rate(durations[-self.min_frames:])  # until a window has more
        span = self.window_seconds
        while True:
            first = int(np.searchsorted(times, self._now - span, side="right"))
            recent = durations[max(0, min(first, len(durations) - self.min_frames)):]
            if len(recent) >= self.min_frames and self._target is not None:
                fps, spread = _median_rate(recent)
                if fps * np.exp(-spread) >= self._target:
                    return fps, spread, "ABOVE"
                if fps * np.exp(spread) < self._target:
                    return fps, spread, "BELOW"
            if span >= self.max_window_seconds:
                break
            span = min(2 * span, self.max_window_seconds)
        if (measured < self.max_window_seconds or len(durations) < self.min_frames
                or self._target is None):
            return fps, spread, "UNSURE"
        # within the noise of the target after the longest window: it holds (deciding by
        # the median alone, frame after frame, would coarsen every rate near the target)
        return fps, spread, "NEAR"


def _median_rate(durations):
    """One over the median of frame `durations` (s), and :data:`FRAME_CONFIDENCE` standard
    errors of its logarithm (the median's error, 1.25 σ / √n, with σ the standard deviation
    of the log durations: unlike a robust spread, it does not come out near 0 by chance in
    a window of a few frames, and an upload's slow frame widens it); (None, 0) without
    frames."""
    if len(durations) == 0:
        return None, 0.0
    logs = np.log(np.maximum(durations, 1e-9))
    sigma = np.std(logs, ddof=1) if len(logs) > 1 else 0.0
    return (1.0 / max(float(np.median(durations)), 1e-9),
            float(FRAME_CONFIDENCE * 1.2533 * sigma / np.sqrt(len(logs))))


@dataclass(frozen=True)
class FrameRateState:
    """
    What :class:`FrameRateLevel` knows and will do next: what the sidebar shows.

    Attributes
    ----------
    level, top_level : int
        The level drawn, and the coarsest there is.
    floor : int or None
        The coarsest level it may drop to (None: `top_level`).
    target_fps : float or None
        The target of the last frame (None before the first).
    fps : float or None
        The measured rate (one over the window's median frame time); None without frames.
    frames, min_frames : int
        Frames in the window, and the fewest it decides on.
    measured_seconds, window_seconds : float
        How long it has measured since the last change, and how long it must.
    verdict : {"ABOVE", "BELOW", "NEAR", "UNSURE"}
        The rate against the target, as far as its frames tell: "NEAR" is within its noise
        after the longest window (held, as "ABOVE" is).
    spread : float
        The rate's uncertainty: it lies within a factor ``exp(spread)`` of `fps`.
    max_window_seconds : float
        How long it measures a rate it cannot tell from the target.
    next_change : float or None
        The earliest time (the clock of ``update``'s `now`) of the next change of level; None
        before the first (which needs no wait).
    """

    level: int
    top_level: int
    target_fps: Optional[float]
    fps: Optional[float]
    frames: int
    min_frames: int
    measured_seconds: float
    window_seconds: float
    next_change: Optional[float]
    verdict: str = "UNSURE"
    spread: float = 0.0
    max_window_seconds: float = FRAME_WINDOW_MAX_SECONDS
    floor: Optional[int] = None

    @property
    def phase(self):
        """``"MEASURING"`` (the window is not full yet), ``"COARSER"`` (below the target:
        one level coarser once the hold is over), ``"HOLDING"`` (at or above the target),
        ``"COARSEST"`` (below the target at the coarsest level) or ``"FLOOR"`` (below the
        target at the floor, a finer level than the coarsest: the target is out of reach at
        the detail the user allows)."""
        if (self.frames < self.min_frames or self.measured_seconds < self.window_seconds
                or self.verdict == "UNSURE"):
            return "MEASURING"
        if self.verdict in ("ABOVE", "NEAR"):
            return "HOLDING"
        floor = self.top_level if self.floor is None else self.floor
        if self.level < floor:
            return "COARSER"
        return "COARSEST" if floor >= self.top_level else "FLOOR"

    @property
    def adapting(self):
        """True while it measures or is about to change: the 3D views should keep drawing,
        since the mode acts only on frames drawn."""
        return self.phase in ("MEASURING", "COARSER")

    def wait_seconds(self, now):
        """Seconds from `now` until the level may change (0 when it may now)."""
        return 0.0 if self.next_change is None else max(0.0, self.next_change - now)

    def lines(self, now):
        """Two short lines for the sidebar, at time `now`: what was measured, and what comes
        next."""
        phase = self.phase
        if phase == "MEASURING":
            if self.frames < self.min_frames:
                progress = f"{self.frames} of {self.min_frames} frames"
            elif self.measured_seconds < self.window_seconds:
                progress = f"{self.measured_seconds:.1f} of {self.window_seconds:g} s"
            else:  # too noisy to tell from the target yet
                progress = (f"{self.fps:.1f} ± {100 * (np.exp(self.spread) - 1):.0f} % fps, "
                            f"up to {self.max_window_seconds:g} s")
            return f"Measuring level {self.level}", progress
        rate = f"{self.fps:.1f} fps" if self.fps < 100 else f"{self.fps:.0f} fps"
        measured = f"{rate}, target {self.target_fps:g}"
        if phase == "HOLDING":
            within = " (within the noise)" if self.verdict == "NEAR" else ""
            return measured, f"Holding level {self.level}{within}"
        if phase == "COARSEST":
            return measured, f"Level {self.level} is the coarsest"
        if phase == "FLOOR":
            return measured, f"Out of reach at floor level {self.level}"
        wait = self.wait_seconds(now)
        return measured, (f"Level {self.level + 1} next frame" if wait <= 0
                          else f"Level {self.level + 1} in {math.ceil(wait)} s")

    def describe(self, now):
        """:meth:`lines` as one line."""
        first, second = self.lines(now)
        return f"{first}: {second[0].lower()}{second[1:]}"
