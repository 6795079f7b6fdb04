"""The thin lens of depth of field: its circle of confusion is the optics' (from lens,
sensor and image width, whatever the projection's other entries), zero at the focus, signed
by side, and settings that make no lens are refused in one line."""

import numpy as np
import pytest

from molod_addon.core.dof import MAX_COC_LIMIT, DepthOfField


def _projection(lens, sensor, aspect):
    p00 = 2 * lens / sensor
    return np.array([[p00, 0, 0, 0], [0, p00 * aspect, 0, 0], [0, 0, -1.001, -0.02],
                     [0, 0, -1, 0]])


def test_the_circle_of_confusion_is_the_thin_lens_one_in_pixels():
    lens, sensor, width = 0.085, 0.036, 1920  # an 85 mm lens, metres
    dof = DepthOfField(focus_distance=3.0, fstop=1.8, focal_length=lens)
    depth = np.array([1.0, 2.0, 3.0, 4.5, 10.0, np.inf])
    aperture, finite = lens / 1.8, depth[:-1]
    on_sensor = np.append(aperture * lens * np.abs(finite - 3.0) / (finite * (3.0 - lens)),
                          aperture * lens / (3.0 - lens))  # and the limit at infinity
    expected = on_sensor / sensor * width
    got = dof.coc_pixels(depth, _projection(lens, sensor, 16 / 9), width)
    np.testing.assert_allclose(np.abs(got), expected, rtol=1e-12)
    assert np.all(got[:2] < 0) and got[2] == 0 and np.all(got[3:] > 0)
    assert dof.aperture_diameter == pytest.approx(lens / 1.8)


@pytest.mark.parametrize("settings, message", [
    ({"fstop": 0.0}, "the f-stop must be > 0 (got 0)"),
    ({"fstop": float("nan")}, "fstop must be a finite number"),
    ({"focus_distance": 0.04}, "the focus distance (0.04) must lie beyond the focal length "
                               "(0.05)"),
    ({"max_coc": 0.5}, f"the largest circle of confusion must be within 1..{MAX_COC_LIMIT:g} "
                       "pixels (got 0.5)"),
    ({"max_coc": 1000.0}, f"the largest circle of confusion must be within "
                          f"1..{MAX_COC_LIMIT:g} pixels (got 1000)"),
])
def test_settings_that_make_no_lens_are_refused(settings, message):
    values = dict(focus_distance=2.0, fstop=2.8, focal_length=0.05) | settings
    with pytest.raises(ValueError) as refused:
        DepthOfField(**values)
    assert str(refused.value) == f"depth of field: {message}"
