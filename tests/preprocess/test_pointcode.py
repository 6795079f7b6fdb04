import numpy as np
import pytest

from preprocess.pointcode import (MAX_PARENT_ID, RADIUS_MAX, RADIUS_MIN, decode_radius,
                                  encode_radius, pack_points, unpack_points)


def test_radius_round_trip_within_a_hundredth_of_an_angstrom():
    radius = np.linspace(0.5, 60.0, 200_001)
    assert np.abs(decode_radius(encode_radius(radius)) - radius).max() < 0.01


def test_radii_outside_the_range_are_clamped_with_a_warning_not_wrapped():
    with pytest.warns(UserWarning, match="2 radii outside 0.5–4096 Å were clamped"):
        code = encode_radius([0.1, 5000.0, 1.7])
    decoded = decode_radius(code)
    assert decoded[0] == pytest.approx(RADIUS_MIN, abs=1e-4)
    assert decoded[1] == pytest.approx(RADIUS_MAX, rel=1e-4)
    assert decoded[2] == pytest.approx(1.7, abs=0.01)
    assert code.max() <= 0xFFFF


def test_pack_unpack_keeps_every_field():
    rng = np.random.default_rng(0)
    n = 1000
    position = rng.uniform(-500, 500, (n, 3)).astype(np.float32)
    radius = rng.uniform(0.5, 60, n)
    parent = rng.integers(0, MAX_PARENT_ID + 1, n)
    parent[:2] = [0, MAX_PARENT_ID]
    heir = rng.random(n) < 0.3
    points = pack_points(position, radius, parent, heir)
    assert points.dtype == np.dtype("<u4") and points.shape == (n, 4)
    assert points.nbytes == 16 * n
    out_position, out_radius, out_parent, out_heir = unpack_points(points)
    np.testing.assert_array_equal(out_position, position)  # bit for bit
    assert np.abs(out_radius - radius).max() < 0.01
    np.testing.assert_array_equal(out_parent, parent)
    np.testing.assert_array_equal(out_heir, heir)
    # the layout the shaders read: radius in bits 0-15, parent 16-30, heir 31
    word = points[:, 3]
    np.testing.assert_array_equal(word >> 31, heir)
    np.testing.assert_array_equal((word >> 16) & 0x7FFF, parent)


def test_parent_ids_beyond_15_bits_are_refused():
    with pytest.raises(ValueError, match="0..32767"):
        pack_points(np.zeros((1, 3)), [1.0], [MAX_PARENT_ID + 1], [False])
