"""Planning the frames of an instanced data set (1f2n assembly 1: 60 copies of one stored
page): culling, levels and GPU slots per copy, and what Realize places per copy, without a
GPU."""

import numpy as np
import pytest

from molod_addon.core.dataset import Dataset
from molod_addon.core.frame import DrawItem, Residency, plan_copies
from molod_addon.core.lod import LodSettings

from blender_scene import look_at, perspective


def _copies(path, **settings):
    """The data set at `path`, a draw item of it with `settings`, the centres of its copies'
    boxes and the middle of its atoms (Å). By element unless `settings` say otherwise: its
    copies look alike and share slots (by chain, each copy's chains have their own colours)."""
    dataset = Dataset(path)
    low, high = dataset.atom_bounds()
    settings = {"colour_scheme": "ELEMENT", **settings}
    return (dataset, DrawItem(dataset, np.eye(4), **settings),
            (dataset.box_min + dataset.box_max) / 2, (low + high) / 2)


def test_the_pages_of_an_instanced_file_are_its_copies(lod_1f2n, lod_1f2n_flat):
    dataset = Dataset(lod_1f2n)
    assert dataset.instanced and dataset.n_instances == dataset.n_pages == 60
    assert dataset.points_total == Dataset(lod_1f2n_flat).points_total == 283_800
    assert np.array_equal(dataset.stored_page, np.zeros(60))
    # each copy's box encloses its atoms where the copy is placed
    for page in (0, 17, 59):
        from molod_addon.core._preprocess import unpack_points

        position, radius, _, _ = unpack_points(dataset.points(page, 0))
        placed = dataset.placed(page, position)
        assert (placed - radius[:, None] >= dataset.level_box_min[page, 0] - 1e-3).all()
        assert (placed + radius[:, None] <= dataset.level_box_max[page, 0] + 1e-3).all()
    assert not Dataset(lod_1f2n_flat).instanced


def test_a_near_copy_is_drawn_finer_than_a_far_one_from_shared_slots(lod_1f2n):
    dataset, item, centres, middle = _copies(
        lod_1f2n, lod=LodSettings(mode="AUTO", error_pixels=4.0))
    near_copy = int(np.argmax(centres[:, 2]))
    eye = centres[near_copy] + (centres[near_copy] - middle) / np.linalg.norm(
        centres[near_copy] - middle) * 60.0
    view = look_at(eye, middle)
    plan = plan_copies([item], Residency(item), view, perspective(np.radians(60), 1.0, 1.0, 2e3),
                     100)
    level_of = dict(zip(plan.selection.pages.tolist(), plan.selection.fine.tolist()))
    far_copy = int(np.argmin(centres @ (eye - middle)))
    assert level_of[near_copy] == 0 and level_of.get(far_copy, 7) >= 2
    # one stored page: one slot per level drawn, whatever the number of copies at it
    levels = sorted(set(level_of.values()))
    assert len(plan.cache.uploads) == len(levels)
    assert sorted(level for _, _, level in plan.cache.uploads) == levels
    assert len(plan.drawn) == len(plan.selection.pages) and not len(plan.overflow)


def test_copies_outside_the_view_are_not_planned(lod_1f2n):
    dataset, item, centres, middle = _copies(
        lod_1f2n, lod=LodSettings(mode="MANUAL", render_level=0.0))
    target = int(np.argmax(centres[:, 0]))
    # from the capsid's centre, a narrow view out through one copy
    plan = plan_copies([item], Residency(item), look_at(middle, centres[target]),
                     perspective(np.radians(4), 1.0, 1.0, 5e3), 512)
    # the copies whose boxes reach into the narrow cone, of 60
    assert target in plan.selection.pages.tolist() and len(plan.selection.pages) <= 10
    assert len(plan.cache.uploads) == 1 and len(plan.drawn) == len(plan.selection.pages)


def test_copies_coloured_by_chain_share_one_slot_with_each_class_s_colours(lod_1f2n):
    dataset, item, _, middle = _copies(lod_1f2n, colour_scheme="CHAIN",
                                       lod=LodSettings(mode="MANUAL", render_level=0.0))
    classes, count = dataset.chain_classes("CHAIN")
    # three chains a copy, twelve palette colours: copy i starts at colour 3i mod 12
    assert count == 4 and np.array_equal(classes, np.arange(60) % 4)
    assert dataset.chain_classes("ELEMENT")[1] == 1
    plan = plan_copies([item], Residency(item), look_at(middle + [0, 1500.0, 0], middle),
                     perspective(np.radians(30), 1.0, 10.0, 5e3), 512)
    # one slot for the 60 copies of the stored page at level 0 (from 1,500 Å, 4 blocks)
    assert sorted(plan.drawn.tolist()) == list(range(60)) and len(plan.cache.uploads) == 1
    assert len(plan.selection) == 4 and plan.pages_visible().tolist() == [60]
    first, fifth = (dataset.colours(page, 0, "CHAIN") for page in (0, 4))
    assert np.array_equal(first, fifth)  # copies 0 and 4: colours 0-2 and 12-14 = 0-2
    assert not np.array_equal(first, dataset.colours(1, 0, "CHAIN"))
    # the slot holds the colours of each class, the class of copy 1 second
    (_, _, arrays), = plan.upload_arrays()
    count = dataset.counts[0, 0]
    assert np.array_equal(arrays.colours[count:2 * count], dataset.colours(1, 0, "CHAIN"))


def test_realize_places_every_copy_as_the_flattened_file_holds_it(lod_1f2n, lod_1f2n_flat):
    from molod_addon.core.realize import realized_points

    def realized(lod):
        _, item, _, middle = _copies(lod, lod=LodSettings(mode="MANUAL", render_level=0.0))
        view = look_at(middle + [0, 1500.0, 0], middle)
        position, radius, colour = realized_points(
            item, [(view, perspective(np.radians(30), 1.0, 10.0, 5e3))], 512)
        order = np.lexsort(np.round(position, 2).T)
        return position[order], radius[order], colour[order]

    instanced, flattened = realized(lod_1f2n), realized(lod_1f2n_flat)
    assert len(instanced[0]) == len(flattened[0]) == 283_800
    assert np.abs(instanced[0] - flattened[0]).max() <= 1e-3
    assert np.array_equal(instanced[1], flattened[1])
    assert np.array_equal(instanced[2], flattened[2])


def _placed(prototypes):
    """Every copy's points of `prototypes` placed in the file: positions, radii, colours."""
    positions, radii, colours = [], [], []
    for prototype in prototypes:
        rotation, translation = prototype.transforms[:, :3, :3], prototype.transforms[:, :3, 3]
        placed = np.einsum("kij,mj->kmi", rotation, prototype.position.astype(np.float64))
        positions.append((placed + translation[:, None]).reshape(-1, 3))
        radii.append(np.tile(prototype.radius, len(prototype.pages)))
        colours.append(np.tile(prototype.colour, (len(prototype.pages), 1)))
    return np.concatenate(positions), np.concatenate(radii), np.concatenate(colours)


def test_realized_prototypes_place_the_points_realize_gives_once_per_look(lod_1f2n):
    from molod_addon.core.colouring import ChainStyle
    from molod_addon.core.realize import realized_points, realized_prototypes

    # near one side of the capsid, by chain, one chain group hidden: copies at several levels
    # in four colour classes, the far side culled
    dataset, item, centres, middle = _copies(
        lod_1f2n, colour_scheme="CHAIN", chain_style=ChainStyle.of(hidden={"C"}),
        lod=LodSettings(mode="AUTO", error_pixels=4.0))
    near = int(np.argmax(centres[:, 2]))
    view = look_at(centres[near] + (centres[near] - middle) * 0.4, middle)
    views = [(view, perspective(np.radians(30), 1.0, 1.0, 2e3))]
    prototypes = realized_prototypes(item, views, 200)
    flat = realized_points(item, views, 200)
    looks = {(p.stored_page, p.level, p.colour_class) for p in prototypes}
    assert len(looks) == len(prototypes) >= 6
    assert len({p.level for p in prototypes}) >= 2
    assert len({p.colour_class for p in prototypes}) == 4
    pages = np.concatenate([p.pages for p in prototypes])
    assert len(pages) == len(set(pages.tolist())) < 60
    # the same points, placed alike (1e-3 Å), with the same radii and colours
    assert sum(p.placed_points for p in prototypes) == len(flat[0])
    from scipy.spatial import cKDTree

    ours = _placed(prototypes)
    distance, match = cKDTree(flat[0]).query(ours[0])
    assert distance.max() <= 1e-3 and len(np.unique(match)) == len(match)
    assert np.array_equal(ours[1], flat[1][match]) and np.array_equal(ours[2], flat[2][match])
    # what is stored: each look once, far fewer points than are placed
    assert sum(len(p.position) for p in prototypes) < len(flat[0]) / 5
    for p in prototypes:
        assert p.transforms.shape == (len(p.pages), 4, 4) and p.position.dtype == np.float32


def test_instance_placements_are_the_transforms_rotation_translation_and_sign(lod_1f2n):
    from molod_addon.core.realize import instance_placements

    transforms = Dataset(lod_1f2n).instance_transform
    mirrored = transforms[:3] @ np.diag([1.0, -1.0, 1.0, 1.0])  # a reflection, det -1
    translation, quaternion, sign = instance_placements(np.concatenate([transforms, mirrored]))
    w, x, y, z = quaternion.T
    rotation = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)
    expected = np.concatenate([transforms, mirrored])
    assert np.allclose(np.linalg.norm(quaternion, axis=1), 1.0) and (w >= 0).all()
    # the file's rotations are orthonormal to ~1e-8: the quaternions give the nearest rotation
    assert np.abs(sign[:, None, None] * rotation - expected[:, :3, :3]).max() < 1e-7
    assert np.array_equal(translation, expected[:, :3, 3])
    assert np.array_equal(sign, [1.0] * 60 + [-1.0] * 3)
    # the identity, and a half turn (trace -1, where the usual formula divides by ~0)
    _, quaternion, _ = instance_placements(np.stack([np.eye(4), np.diag([1.0, -1, -1, 1])]))
    assert np.allclose(np.abs(quaternion), [[1, 0, 0, 0], [0, 1, 0, 0]])
    with pytest.raises(ValueError, match="not a rotation"):
        instance_placements(np.diag([2.0, 1, 1, 1]))
