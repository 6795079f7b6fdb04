"""An ensemble's ingredients on real pixels through the MOLOD engine (PetWorld's virion): a
hidden ingredient's copies leave the frame before it is planned, and what is left is exactly
the other ingredients."""

import numpy as np
import pytest

from blender_scene import Scene, camera_at, perspective

SIZE = (96, 96)
pytestmark = pytest.mark.slow  # the virion's build and three renders


def _render(scene, dataset_bounds):
    low, high = (np.array(dataset_bounds[key]) for key in ("min", "max"))
    centre, radius = (low + high) / 2, float(np.linalg.norm(high - low) / 2)
    view = camera_at(centre[2] + 3 * radius, centre[0], centre[1])
    return scene.render(view, perspective(np.radians(40), 1.0, radius, 5 * radius), SIZE)


def test_a_hidden_ingredient_is_left_out_before_it_is_planned_and_the_rest_drawn_exactly(
        lod_virion, monkeypatch):
    from molod_addon.blender.scene import open_dataset
    from molod_addon.core.dataset import Dataset

    scene = Scene()
    holder = scene.add(lod_virion, colour_scheme="INGREDIENT", lod_mode="MANUAL",
                       render_level=3.0)
    dataset = open_dataset(holder.molod.lod_path)
    bounds = dataset.metadata["bounds"]
    every = _render(scene, bounds)
    spike_pages = int(np.isin(dataset._lod.instances["prototype"][dataset.page_instance],
                              [i for i, p in enumerate(dataset.metadata["prototypes"])
                               if p["ingredient"] == "S"]).sum())
    assert spike_pages == 240  # 30 spikes of 8 pages

    holder.molod.chain_groups["S"].show = False
    culled = _render(scene, bounds)
    assert culled["stats"]["pages_visible"] == every["stats"]["pages_visible"] - spike_pages
    # the spikes stand out of the membrane: where only they were, nothing is left
    only_spikes = (every["colour"][..., 3] > 0) & (culled["colour"][..., 3] == 0)
    assert only_spikes.sum() > 50

    # the same frame as drawing the spikes' points transparent (as before they were culled)
    monkeypatch.setattr(Dataset, "hidden_pages", lambda self, chains: None)
    transparent = _render(scene, bounds)
    assert transparent["stats"]["pages_visible"] == every["stats"]["pages_visible"]
    # the same pixels; colours and depths agree to their rounding (the renderer fits its
    # depth range to what it draws, which the spikes' boxes widen)
    assert np.array_equal(culled["colour"][..., 3] > 0, transparent["colour"][..., 3] > 0)
    assert np.abs(culled["colour"] - transparent["colour"]).max() < 1e-3
    assert np.allclose(culled["depth"], transparent["depth"], rtol=1e-6, atol=0)
