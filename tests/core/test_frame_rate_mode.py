"""The frame-rate LOD mode's decisions and what it reports (the sidebar shows its lines):
measured over a time window of frames, not 64 of them, judged by each frame's own time."""

import numpy as np
import pytest

from molod_addon.core.lod import (FRAME_HOLD_SECONDS, FRAME_WINDOW_FRAMES,
                                  FRAME_WINDOW_MAX_SECONDS, FrameRateLevel, FrameRateState,
                                  LodSettings, page_levels)


def _feed(controller, seconds, count, now, target_fps=30.0):
    """`count` frames of `seconds` each from time `now`; returns the time after them and the
    states after each frame."""
    states = []
    for _ in range(count):
        now += seconds
        controller.update(seconds, now, target_fps)
        states.append(controller.state())
    return now, states


def test_before_any_frame_it_is_measuring_and_says_it_needs_frames():
    state = FrameRateLevel().state()
    assert state.phase == "MEASURING" and state.adapting and state.fps is None
    assert state.lines(0.0) == ("Measuring level 0", f"0 of {FRAME_WINDOW_FRAMES} frames")


def test_slow_software_frames_decide_within_five_frames_not_sixty_four():
    """1.6 s frames (llvmpipe): the thesis' 64-frame mean would need 100 s of drawing."""
    controller = FrameRateLevel(basic_level=0, top_level=7)
    now, states = _feed(controller, 1.6, FRAME_WINDOW_FRAMES - 1, 0.0)
    assert [s.lines(now)[1] for s in states] == [f"{k} of 5 frames" for k in range(1, 5)]
    assert all(s.phase == "MEASURING" and s.level == 0 for s in states)
    now, _ = _feed(controller, 1.6, 1, now)
    # the fifth frame decides: one level coarser at once (no change to wait for yet)
    assert controller.level == 1
    state = controller.state()
    assert state.phase == "MEASURING" and state.frames == 0  # level 1 is judged by its own
    assert state.lines(now) == ("Measuring level 1", "0 of 5 frames")
    # still slow at level 1: coarser again only 10 s after the last change
    now, states = _feed(controller, 1.6, 5, now)
    assert controller.level == 1 and states[-1].phase == "COARSER" and states[-1].adapting
    wait = states[-1].wait_seconds(now)
    assert 0 < wait <= FRAME_HOLD_SECONDS
    assert states[-1].lines(now) == ("0.6 fps, target 30", f"Level 2 in {int(-(-wait // 1))} s")
    assert states[-1].describe(now) == f"0.6 fps, target 30: level 2 in {int(-(-wait // 1))} s"
    assert states[-1].lines(states[-1].next_change)[1] == "Level 2 next frame"
    now, _ = _feed(controller, 1.6, 3, now)  # 4.8 s more: the hold is over
    assert controller.level == 2


def test_fast_frames_hold_the_level_and_stop_adapting():
    controller = FrameRateLevel()
    now, states = _feed(controller, 0.01, 600, 0.0)  # 100 fps, target 30
    assert controller.level == 0
    state = states[-1]
    assert state.phase == "HOLDING" and not state.adapting
    assert state.lines(now) == ("100 fps, target 30", "Holding level 0")
    # the window keeps the last seconds of frames (for noisy rates), not every frame drawn
    assert 395 <= state.frames <= 402


def test_a_frame_rate_below_the_target_for_less_than_half_the_window_changes_nothing():
    """One slow frame (the frame that uploads a new level's pages, or a hitch) among fast
    ones: the median of the window ignores it, the mean of 64 frames would not."""
    controller = FrameRateLevel()
    now, _ = _feed(controller, 1 / 60, 90, 0.0)
    now, _ = _feed(controller, 2.0, 1, now)
    now, states = _feed(controller, 1 / 60, 30, now)
    assert controller.level == 0 and all(s.phase == "HOLDING" for s in states)


def test_a_view_that_turns_slow_is_seen_within_about_a_second():
    controller = FrameRateLevel()
    now, _ = _feed(controller, 1 / 60, 300, 0.0)  # 5 s at 60 fps
    slow_from = now
    while controller.level == 0:
        now, _ = _feed(controller, 1 / 20, 1, now)  # 20 fps
    assert now - slow_from <= 1.0


def test_the_coarsest_level_is_reported_and_ends_the_adapting():
    controller = FrameRateLevel(basic_level=0, top_level=1)
    now, _ = _feed(controller, 0.5, 5, 0.0)
    assert controller.level == 1
    now, states = _feed(controller, 0.5, 5, now)
    state = states[-1]
    assert state.phase == "COARSEST" and not state.adapting
    assert state.lines(now) == ("2.0 fps, target 30", "Level 1 is the coarsest")


def test_measuring_for_the_window_after_enough_frames_says_how_long():
    controller = FrameRateLevel(window_seconds=1.0)
    now, states = _feed(controller, 0.1, 6, 0.0)  # 6 frames, 0.5 s since the first
    assert states[-1].phase == "MEASURING"
    assert states[-1].lines(now) == ("Measuring level 0", "0.5 of 1 s")


def test_a_state_is_a_plain_value():
    state = FrameRateState(level=2, top_level=7, target_fps=30.0, fps=12.34, frames=5,
                           min_frames=5, measured_seconds=1.5, window_seconds=1.0,
                           next_change=100.0, verdict="BELOW")
    assert state.phase == "COARSER"
    assert state.describe(94.2) == "12.3 fps, target 30: level 3 in 6 s"
    with pytest.raises(AttributeError):
        state.level = 3


# --- stability under noisy frame times (issue 16: where the LOD modes fail) ---

def _noisy_run(fps_of_level, target_fps, seconds, sigma, seed, spike_every=None):
    """Draw for `seconds` with frame times that scatter log-normally (σ = `sigma`) about
    1 / fps_of_level(level), one `spike_every`-th frame taking 2 s (an upload); returns the
    level after each frame and the time each frame ended (s)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    controller, now, frame = FrameRateLevel(basic_level=0, top_level=7), 0.0, 0
    levels, times = [], []
    while now < seconds:
        duration = rng.lognormal(np.log(1 / fps_of_level(controller.level)), sigma)
        frame += 1
        if spike_every and frame % spike_every == 0:
            duration = 2.0
        now += duration
        levels.append(controller.update(duration, now, target_fps))
        times.append(now)
    return levels, times


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(6))
def test_noise_about_a_rate_above_the_target_never_coarsens(seed):
    """36 fps against a target of 30, frame times scattered by a factor 0.45-2.2 (5th-95th
    percentile) and a 2 s upload every 50 frames: level 0 is kept for a minute. Judged by
    the median of each second alone, 20 of 20 such minutes coarsened."""
    levels, _ = _noisy_run(lambda level: 36.0 * 2 ** level, 30.0, 60.0, sigma=0.5, seed=seed,
                        spike_every=50)
    assert set(levels) == {0}


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(6))
def test_noise_about_a_rate_below_the_target_coarsens_once_and_holds(seed):
    """24 fps at level 0, 48 at level 1, target 30: one step, taken within the longest
    window, then held through half a minute of the same noise."""
    levels, times = _noisy_run(lambda level: 24.0 * 2 ** level, 30.0, 30.0, sigma=0.5,
                               seed=seed)
    first = levels.index(1)
    assert times[first] <= FRAME_WINDOW_MAX_SECONDS + 0.5
    assert set(levels[first:]) == {1}  # no step back and none further


def test_a_rate_within_its_noise_of_the_target_holds_and_says_so():
    levels, _ = _noisy_run(lambda level: 30.5 * 2 ** level, 30.0, 20.0, sigma=0.5, seed=1)
    assert set(levels) == {0}


def test_a_target_out_of_reach_stops_at_the_floor_and_says_so():
    """A machine that never reaches its target: without a floor the level goes to the top
    (one sphere per page); with one it holds there and says the target is out of reach."""
    def run(floor):
        controller = FrameRateLevel(basic_level=0, top_level=7)
        now = 0.0
        for _ in range(40):  # 40 × 5 frames of 0.5 s: 100 s, ten holds
            now, states = _feed_floor(controller, 0.5, 5, now, floor)
        return controller, states[-1], now

    controller, state, now = run(None)
    assert controller.level == 7 and state.phase == "COARSEST"
    controller, state, now = run(3)
    assert controller.level == 3 and state.phase == "FLOOR" and not state.adapting
    assert state.lines(now) == ("2.0 fps, target 30", "Out of reach at floor level 3")
    # a floor set finer than the level holds at once; one finer than the basic level is it
    controller.update(0.5, now + 0.5, 30.0, floor=1)
    assert controller.level == 1
    assert FrameRateLevel(basic_level=2).update(0.5, 0.5, 30.0, floor=0) == 2


def _feed_floor(controller, seconds, count, now, floor):
    states = []
    for _ in range(count):
        now += seconds
        controller.update(seconds, now, 30.0, floor)
        states.append(controller.state())
    return now, states


def test_the_frame_rate_level_drawn_never_passes_the_floor():
    settings = LodSettings(mode="FRAMERATE", framerate_floor=2)
    error = np.zeros((3, 8))
    level = page_levels(settings, 8, np.ones(3), np.ones(3), error, framerate_level=5)
    assert level.tolist() == [2.0, 2.0, 2.0]
