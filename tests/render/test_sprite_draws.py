"""Points drawn as sprites (one vertex a point, core/sprites.py) draw what the instanced quads
draw: the same points, the same depths, and a pixel more where a quad's snapped edge missed
a silhouette; a sphere too large for a sprite, or one that reaches off the screen, is drawn
whole."""

import numpy as np
import pytest

from molod_addon.core.dataset import Dataset
from molod_addon.render.passes import points

from blender_scene import Scene, atoms_lod, camera_at, perspective


@pytest.fixture
def quads_only(monkeypatch):
    """Every run drawn as instanced quads."""
    def use_quads():
        monkeypatch.setattr(points, "sprite_limit", lambda *args: -1.0)
    return use_quads


def _depth(frame):
    return np.where(frame["colour"][..., 3] > 0, frame["depth"], np.inf)


def test_sprites_draw_the_quads_pixels_and_only_silhouette_pixels_more(lod_1f2n, quads_only):
    dataset = Dataset(lod_1f2n)
    centre = (dataset.box_min.min(0) + dataset.box_max.max(0)) / 2
    scene = Scene()
    holder = scene.add(lod_1f2n, lod_mode="MANUAL", render_level=0.0)
    holder.molod.occlusion_culling = False
    view = camera_at(centre[2] + 700, centre[0], centre[1])
    projection = perspective(np.radians(30), 1.0, 100, 2000)
    sprites = scene.render(view, projection, (320, 320))
    quads_only()
    quads = scene.render(view, projection, (320, 320))
    assert sprites["stats"]["sprite_draw_calls"] == sprites["stats"]["draw_calls"] > 0
    assert quads["stats"]["sprite_draw_calls"] == 0
    assert sprites["stats"]["points_drawn"] == quads["stats"]["points_drawn"] == 283_800
    near, far = _depth(sprites), _depth(quads)
    assert np.all(near <= far + 1e-6)  # nothing the quads drew is missing
    differ = np.abs(sprites["colour"] - quads["colour"]).max(axis=-1) > 1e-3
    assert differ.sum() <= 1e-3 * differ.size  # (a handful of the 102,400)


def _one_atom_frames(tmp_path, quads_only, distance, x_offset, size=(200, 160)):
    path = atoms_lod(tmp_path / "one.lod", [[0, 0, 0]])
    scene = Scene()
    scene.add(path)
    projection = perspective(np.radians(30), size[0] / size[1], 0.5, 100)
    view = camera_at(distance, x_offset)
    sprites = scene.render(view, projection, size)
    quads_only()
    return sprites, scene.render(view, projection, size)


@pytest.mark.parametrize("distance, x_offset, as_sprite", [
    (80.0, 0.0, True),    # a disc of about 12 pixels
    (6.0, 0.0, False),    # of about 90: too large for a sprite
    (80.0, 27.5, True),   # its centre a little off the left edge: its right part shows
])
def test_one_atom_as_a_sprite_or_a_quad_covers_the_same_disc(tmp_path, quads_only, distance,
                                                             x_offset, as_sprite):
    sprites, quads = _one_atom_frames(tmp_path, quads_only, distance, x_offset)
    assert sprites["stats"]["sprite_draw_calls"] == int(as_sprite)
    covered = sprites["colour"][..., 3] > 0
    assert 20 < covered.sum() < covered.size
    missed = covered != (quads["colour"][..., 3] > 0)
    assert missed.sum() <= 2  # at most a silhouette pixel or two
    both = covered & (quads["colour"][..., 3] > 0)
    np.testing.assert_allclose(sprites["depth"][both], quads["depth"][both], rtol=1e-6)
    if x_offset:  # the disc is cut by the screen's left edge
        columns = np.flatnonzero(covered.any(axis=0))
        assert columns[0] == 0 and columns[-1] < 8
