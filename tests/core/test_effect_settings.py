"""The parameters of ambient occlusion and edges (core.effects): what they refuse, in one line
that names the setting (their pictures are tested in tests/render/test_effects.py)."""

import math

import pytest

from molod_addon.core.effects import EDGE_MAX_WIDTH, AmbientOcclusion, Edges


@pytest.mark.parametrize("values, message", [
    (dict(radius=0.0), "ambient occlusion: the radius must be > 0 (got 0)"),
    (dict(radius=-1.0), "ambient occlusion: the radius must be > 0 (got -1)"),
    (dict(radius=math.nan), "ambient occlusion: radius must be a finite number (got nan)"),
    (dict(radius=1.0, intensity=5.0),
     "ambient occlusion: the intensity must be within 0..4 (got 5)"),
])
def test_ambient_occlusion_refuses_what_makes_no_shade(values, message):
    with pytest.raises(ValueError) as error:
        AmbientOcclusion(**values)
    assert str(error.value) == message


@pytest.mark.parametrize("values, message", [
    (dict(depth_jump=0.0), "edges: the depth jump must be > 0 (got 0)"),
    (dict(depth_jump=math.inf), "edges: depth_jump must be a finite number (got inf)"),
    (dict(depth_jump=1.0, outline_width=EDGE_MAX_WIDTH + 1),
     "edges: the outline width must be within 0..16 pixels (got 17)"),
    (dict(depth_jump=1.0, halo_width=-1.0),
     "edges: the halo width must be within 0..16 pixels (got -1)"),
    (dict(depth_jump=1.0, halo_strength=1.5),
     "edges: the halo strength must be within 0..1 (got 1.5)"),
])
def test_edges_refuse_widths_and_strengths_out_of_range(values, message):
    with pytest.raises(ValueError) as error:
        Edges(**values)
    assert str(error.value) == message
