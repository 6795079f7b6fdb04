"""Numbers where float32 runs out, on real pixels (MOLOD engine, llvmpipe): a structure 10⁵ and
10⁶ Å from the origin renders as at the origin; a camera between atoms and atoms at the near
plane draw what a ray tracer sees; a camera 10⁶ Å away with Blender's clip start of 10 Å still
depth-tests its atoms; a page of one atom beside pages of 32,768 is drawn at its size at every
level. References are traced in numpy (float64) or rendered where float32 has room."""

import numpy as np
import pytest

from molod_addon.core.dataset import Dataset
from molod_addon.core.frustum import box_corners, with_near_plane
from preprocess.build import build_lod_from_atoms
from preprocess.formats import MAX_COORDINATE
from preprocess.structure import Atoms, read_structure

from blender_scene import Scene, atoms_lod, camera_at, look_at, perspective
from conftest import data_file

SCALE = float(np.float32(0.01))  # Blender units per Å, as Blender's float32 object scale holds it
CARBON = 1.70  # Å
#: An oblique view direction (from the target to the camera), so that no axis is special.
DIRECTION = np.array([0.6, -0.5, 0.62]) / np.linalg.norm([0.6, -0.5, 0.62])


def _with_positions(atoms, position):
    return Atoms(np.asarray(position, np.float32), atoms.radius, atoms.element, atoms.chain,
                 atoms.residue, atoms.element_symbols, atoms.chain_names)


def _differences(a, b):
    """How frame `a` differs from frame `b`: silhouette IoU, the share of the pixels both
    cover whose colour differs by more than 0.02, and their depth errors in Å."""
    covered_a, covered_b = a["colour"][..., 3] > 0, b["colour"][..., 3] > 0
    both = covered_a & covered_b
    colour = np.abs(a["colour"] - b["colour"]).max(axis=-1)[both]
    depth = np.abs(a["depth"] - b["depth"])[both] / SCALE
    return {"iou": (both.sum() / (covered_a | covered_b).sum()),
            "colour_off": (colour > 0.02).mean(), "depth_p99": np.percentile(depth, 99),
            "depth_off": (depth > 0.05).mean(), "covered": int(both.sum())}


def _trace(view, projection, size, centres, radius):
    """
    View depth per pixel (inf: nothing) of spheres traced in float64 as the impostors are
    meant to be: from the near plane along each pixel's ray, the nearest sphere entered in
    front of the near plane, spheres that hold the camera left out.
    """
    inverse = np.linalg.inv(projection)
    ys, xs = np.mgrid[0:size[1], 0:size[0]]
    ndc = np.stack([(xs + 0.5) / size[0] * 2 - 1, (ys + 0.5) / size[1] * 2 - 1], -1)
    ndc = ndc.reshape(-1, 2)

    def unproject(z):
        point = np.concatenate([ndc, np.full((len(ndc), 1), z), np.ones((len(ndc), 1))], 1)
        point = point @ inverse.T
        return point[:, :3] / point[:, 3:]

    origin, far = unproject(-1.0), unproject(1.0)
    direction = (far - origin) / np.linalg.norm(far - origin, axis=1, keepdims=True)
    centre = (np.c_[centres, np.ones(len(centres))] @ view.T)[:, :3]
    centre = centre[np.linalg.norm(centre, axis=1) > radius]
    nearest = np.full(len(origin), np.inf)
    for chunk in np.array_split(np.arange(len(centre)), max(1, len(centre) // 128)):
        offset = origin[:, None, :] - centre[None, chunk]
        b = np.einsum("pck,pk->pc", offset, direction)
        across = offset - b[..., None] * direction[:, None, :]
        h = radius**2 - np.einsum("pck,pck->pc", across, across)
        enter = -b - np.sqrt(np.maximum(h, 0.0))
        depth = -(origin[:, None, 2] + enter * direction[:, None, 2])
        nearest = np.minimum(nearest, np.where((h >= 0) & (enter >= 0), depth, np.inf).min(1))
    return nearest.reshape(size[1], size[0])


def _against_trace(frame, traced):
    """How `frame` differs from `traced` (:func:`_trace`): IoU, the shares of the traced
    pixels missing and drawn besides, the 99th percentile of the depth error, and whether
    every colour and depth is finite."""
    drawn, wanted = frame["colour"][..., 3] > 0, np.isfinite(traced)
    both = drawn & wanted
    return {"iou": (both.sum() / (drawn | wanted).sum()),
            "missing": (wanted & ~drawn).sum() / wanted.sum(),
            "extra": (drawn & ~wanted).sum() / wanted.sum(),
            "depth_p99": np.percentile(np.abs(frame["depth"] - traced)[both], 99),
            "finite": bool(np.isfinite(frame["colour"]).all()
                           and np.isfinite(frame["depth"]).all())}


# -- far from the origin --------------------------------------------------------------------

#: Offsets of 1f2n: 10⁵ Å on each axis, and as far as preprocess accepts (10⁶ Å less the
#: structure's half size), with one negative axis.
OFFSETS = {"1e5": (1e5, 1e5, 1e5),
           "1e6": (MAX_COORDINATE - 100, -(MAX_COORDINATE - 100), MAX_COORDINATE - 100)}


@pytest.fixture(scope="module")
def far_copies(tmp_path_factory):
    """1f2n's deposited model centred at the origin, and per offset a copy moved there and
    the same float32 atoms moved back exactly (float32 holds the moved atoms only to its
    spacing there, ≤ 0.004 Å at 10⁵ and ≤ 0.031 Å at 10⁶: the renderer can be asked to add
    nothing to that). Pages of at most 512 atoms, so that Auto chooses several levels."""
    folder = tmp_path_factory.mktemp("far")
    atoms = read_structure(data_file("1f2n.pdb"))  # 4,730 atoms
    position = atoms.position.astype(np.float64)
    centred = (position - np.round((position.min(0) + position.max(0)) / 2)).astype(np.float32)

    def build(name, positions):
        path = folder / f"{name}.lod"
        build_lod_from_atoms(_with_positions(atoms, positions), path, {"name": path.name},
                             max_atoms_per_page=512)
        return path

    copies = {"origin": build("origin", centred)}
    for name, offset in OFFSETS.items():
        moved = (centred.astype(np.float64) + offset).astype(np.float32)
        copies[name] = build(name, moved)
        copies[f"{name}-back"] = build(f"{name}-back", moved.astype(np.float64) - offset)
    return copies


def _render_at(path, target, distance, lod_mode="AUTO", size=(192, 192)):
    """`path` seen from `distance` Å along DIRECTION from `target` (Å), as Blender holds a
    data set (an Empty at scale 0.01)."""
    scene = Scene()
    scene.add(path, scale=SCALE, lod_mode=lod_mode)
    target = np.asarray(target, np.float64) * SCALE
    view = look_at(target + DIRECTION * distance * SCALE, target)
    projection = perspective(np.radians(40), 1.0, 5 * SCALE, 2000 * SCALE)
    return scene.render(view, projection, size)


@pytest.mark.parametrize("offset", OFFSETS)
def test_a_structure_far_from_the_origin_renders_as_it_does_at_the_origin(far_copies, offset):
    """Before the points were drawn relative to their page's origin, the shader summed
    float32 terms of 10⁶ Å to get view positions of a few Å: at 10⁶ Å 14–20 % of the pixels
    took another colour and depth was off by 2.5–3.7 Å (99th percentile), at 10⁵ Å 0.5 % and
    0.04 Å; now none and 0.0007 Å. Pages, levels and points were the same before too."""
    shift = np.asarray(OFFSETS[offset])
    for distance in (90.0, 250.0):  # close: level 0 nearly everywhere; farther: levels 0, 1, 7
        far = _render_at(far_copies[offset], shift, distance)
        back = _render_at(far_copies[f"{offset}-back"], np.zeros(3), distance)
        far_stats, back_stats = far["stats"], back["stats"]
        # the same pages, the same levels chosen by Auto, the same points drawn
        for key in ("pages_visible", "points_selected", "points_drawn_per_level"):
            assert far_stats[key] == back_stats[key], key
        assert len(far_stats["points_drawn_per_level"]) >= 2 or distance < 100
        found = _differences(far, back)
        assert found["covered"] > 2000
        assert found["iou"] >= 0.999
        assert found["colour_off"] <= 0.001
        assert found["depth_p99"] <= 0.005 and found["depth_off"] <= 0.001
        if offset == "1e5":
            # against the structure itself at the origin: what float32 keeps of the atoms at
            # 10⁵ Å (≤ 0.004 Å) moves seams between atoms in a few pixels, no more
            original = _differences(far, _render_at(far_copies["origin"], np.zeros(3), distance))
            assert original["iou"] >= 0.99 and original["colour_off"] <= 0.01
            assert original["depth_p99"] <= 0.05


# -- cameras inside and at the near plane ---------------------------------------------------


@pytest.fixture(scope="module")
def lattice(tmp_path_factory):
    """Carbon atoms 4 Å apart in a 12³ cube centred at the origin, in 8 pages."""
    grid = np.arange(-22.0, 23.0, 4.0)
    centres = np.stack(np.meshgrid(grid, grid, grid, indexing="ij"), -1).reshape(-1, 3)
    path = atoms_lod(tmp_path_factory.mktemp("lattice") / "lattice.lod", centres,
                     max_atoms_per_page=256)
    return path, centres


@pytest.mark.parametrize("case", ["between atoms", "near plane through the front atoms"])
def test_a_camera_in_the_structure_draws_what_is_in_front_of_it(lattice, case):
    """No NaN, what a float64 ray tracer sees from the near plane (the atom beside the camera
    between atoms was missing before: depth off by 5.9 Å in 1 % of the pixels), pages behind
    culled."""
    path, centres = lattice
    size = (128, 128)
    if case == "between atoms":
        eye, forward, near, fov = np.array([8.0, 12.0, 9.0]), np.array([0.3, 0.5, 0.6]), 0.05, 90
    else:  # the top layer's fronts at z = 23.7; the near plane 0.8 Å away cuts their caps
        eye, forward, near, fov = np.array([0.5, 0.3, 24.2]), np.array([0, 0, -1.0]), 0.8, 60
    view = look_at(eye, eye + forward, up=(0.1, 0.2, 1.0))
    projection = perspective(np.radians(fov), 1.0, near, 200.0)
    scene = Scene()
    scene.add(path, lod_mode="MANUAL")
    frame = scene.render(view, projection, size)
    found = _against_trace(frame, _trace(view, projection, size, centres, CARBON))
    assert found["finite"]
    assert found["iou"] >= 0.995 and found["missing"] <= 0.005 and found["extra"] <= 0.001
    assert found["depth_p99"] <= 0.01
    # pages wholly behind the camera are culled, and none in front is
    dataset = Dataset(path)
    corners = box_corners(dataset.box_min.astype(np.float64), dataset.box_max)
    depth = -(corners @ view[2, :3] + view[2, 3])
    behind = int((depth.max(axis=1) < 0).sum())
    assert frame["stats"]["pages_visible"] <= dataset.n_pages - behind
    if case == "between atoms":
        assert behind >= 1


def test_atoms_reaching_behind_the_camera_draw_their_part_in_front(tmp_path):
    """Atoms that straddle the camera's plane (beside a camera that is not inside them) were
    skipped with those that hold the camera: 86 % of what a 100° lens sees of them was
    missing. Now a rectangle around their part beyond the near plane is traced."""
    centres = np.array([[2.2, 0, 0.2], [-2.3, 0.5, -0.4], [0, 2.4, 1.0],  # straddling
                        [0, 0, -8.0],  # in front
                        [0, 0, 3.0], [0.5, -0.3, 1.8]])  # behind the camera, one within 1.7 Å
    path = atoms_lod(tmp_path / "around.lod", centres)
    size = (128, 128)
    for fov in (100, 140):
        projection = perspective(np.radians(fov), 1.0, 0.05, 100.0)
        scene = Scene()
        scene.add(path, lod_mode="MANUAL")
        frame = scene.render(camera_at(0.0), projection, size)
        traced = _trace(camera_at(0.0), projection, size, centres, CARBON)
        found = _against_trace(frame, traced)
        assert found["finite"] and found["extra"] == 0
        assert found["missing"] <= 0.005 and found["depth_p99"] <= 0.01


# -- a camera 10⁶ Å away --------------------------------------------------------------------


def test_a_camera_a_million_angstrom_away_depth_tests_its_atoms(far_copies):
    """Blender's camera starts clipping at 0.1 m = 10 Å: a float32 window depth then tells
    depths at 10⁶ Å apart only 6000 Å from each other, so the atoms of 1f2n showed in the
    order they were drawn (91 % of the pixels another colour than the exact image), and rays
    traced from far away lost the atoms' radii to rounding (IoU 0.97, 93 % of the pixels off
    with the near plane moved alone). The renderer now moves its depth target's near plane
    to just before what it draws, and traces rays without the cancellation: 0.6 % of the
    pixels differ by more than 0.02 from a render whose camera clips 200 Å before the
    structure, and the Z pass agrees with that render's within 0.2 Å (99th percentile; it
    used to be read back through the camera's window depth, in 6000 Å steps)."""
    distance, field, size = 1e6, 600.0, (128, 128)  # 4.7 Å per pixel: Auto draws level 1
    view = look_at(DIRECTION * distance * SCALE, np.zeros(3))
    fov = 2 * np.arctan(field / 2 / distance)
    frames = {}
    for name, near in (("camera", 10.0), ("tight", distance - 200)):
        scene = Scene()
        scene.add(far_copies["origin"], scale=SCALE, lod_mode="AUTO")
        projection = perspective(fov, 1.0, near * SCALE, 2 * distance * SCALE)
        frames[name] = scene.render(view, projection, size)
    drawn, tight = frames["camera"], frames["tight"]
    # the same levels (occlusion culling, which tests each point against the depth drawn,
    # may cull a point more or less at another depth resolution)
    levels = drawn["stats"]["points_drawn_per_level"]
    assert levels.keys() == tight["stats"]["points_drawn_per_level"].keys()
    assert drawn["stats"]["points_selected"] == tight["stats"]["points_selected"]
    assert min(map(int, levels)) >= 1  # a coarse level
    covered = drawn["colour"][..., 3] > 0
    assert 100 < covered.sum() and (drawn["depth"][covered] < 1e9).all()
    # where its projection says: the structure's centre projects to the image's centre
    rows, cols = np.nonzero(covered)
    expected = np.nonzero(tight["colour"][..., 3] > 0)
    assert abs(rows.mean() - expected[0].mean()) < 0.1
    assert abs(cols.mean() - expected[1].mean()) < 0.1
    found = _differences(drawn, tight)
    assert found["iou"] >= 0.99 and found["colour_off"] <= 0.02
    # the Z pass too: read back from the depth target's own near plane in float64, it does
    # not fall back to what the camera's 10 Å clip start resolves (6000 Å steps here)
    both = covered & (tight["colour"][..., 3] > 0)
    depth_off = np.abs(drawn["depth"][both] - tight["depth"][both]) / SCALE
    assert np.percentile(depth_off, 99) < 0.5  # Å


def test_moving_the_near_plane_keeps_every_depth():
    projection = perspective(np.radians(35), 1.5, 0.1, 1e4)
    infinite = projection.copy()
    infinite[2, 2], infinite[2, 3] = -1.0, -0.2

    def window(p, depth):
        clip = p @ np.array([3.0, -2.0, -depth, 1.0])
        return clip[2] / clip[3] / 2 + 0.5

    for caller in (projection, infinite):
        moved, (a, b) = with_near_plane(caller, 500.0)
        for depth in (500.0, 501.0, 2000.0, 9999.0, 1e4):
            assert a * window(moved, depth) + b == pytest.approx(window(caller, depth), abs=1e-12)
        assert window(moved, 500.0) == pytest.approx(0.0, abs=1e-12)
        assert moved[:2].tolist() == caller[:2].tolist() and moved[3].tolist() == caller[3].tolist()
    assert window(with_near_plane(projection, 500.0)[0], 1e4) == pytest.approx(1.0)
    # nearer than the own near plane, beyond the far plane, or orthographic: unchanged
    for near in (0.05, 2e4, np.inf):
        assert with_near_plane(projection, near)[1] == (1.0, 0.0)
    assert with_near_plane(np.diag([0.1, 0.1, -0.01, 1.0]), 500.0)[1] == (1.0, 0.0)


# -- a page of one atom beside pages of 32,768 ----------------------------------------------

LONE = np.array([300.0, -300.0, 300.0])
#: The centres of the two cubes of :func:`lonely`.
CUBES = np.array([[-40.0, -40.0, -40.0], [40.0, 40.0, 40.0]])


@pytest.fixture(scope="module")
def lonely(tmp_path_factory):
    """Two dense cubes of 32,768 carbon atoms (1.5 Å apart) in opposite octants around the
    origin, each one full page, and one atom alone in a page of its own at LONE."""
    rng = np.random.default_rng(7)
    grid = np.arange(32) * 1.5 - 23.25
    cube = np.stack(np.meshgrid(grid, grid, grid, indexing="ij"), -1).reshape(-1, 3)
    cube = cube + rng.normal(scale=0.15, size=cube.shape)
    centres = np.concatenate([cube + CUBES[0], cube + CUBES[1], LONE[None]])
    path = atoms_lod(tmp_path_factory.mktemp("lonely") / "lonely.lod", centres,
                     max_atoms_per_page=32768)
    dataset = Dataset(path)
    assert sorted(dataset.counts[:, 0].tolist()) == [1, 32768, 32768]
    return path, dataset


def test_a_page_of_one_atom_beside_full_pages_is_drawn_at_its_size_at_every_level(lonely):
    path, dataset = lonely
    size = (256, 256)
    # 31 Å from the lone atom, beside the line to the cubes: it shows off the image's centre
    eye = LONE * (1 + 30 / np.linalg.norm(LONE)) + [6.0, -6.0, 0.0]
    view = look_at(eye * SCALE, np.zeros(3))
    projection = perspective(np.radians(60), 1.0, 1 * SCALE, 2000 * SCALE)
    model_view = view @ np.diag([SCALE, SCALE, SCALE, 1.0])
    traced = _trace(model_view, projection, size, LONE[None], CARBON * SCALE)
    lone_disc = np.isfinite(traced)
    window = np.zeros(size[::-1], bool)
    rows, cols = np.nonzero(lone_disc)
    window[rows.min() - 3:rows.max() + 4, cols.min() - 3:cols.max() + 4] = True
    behind_lone = traced[lone_disc].max() + 5 * SCALE  # the cubes lie far behind it
    # the pixels the cubes' centres project to
    clip = (projection @ model_view @ np.c_[CUBES, np.ones(2)].T).T
    cube_pixels = [(int((y / w + 1) / 2 * size[1]), int((x / w + 1) / 2 * size[0]))
                   for x, y, _, w in clip]
    top = dataset.n_levels - 1
    scene = Scene()
    holder = scene.add(path, scale=SCALE, lod_mode="MANUAL")
    for level in [*range(dataset.n_levels), 2.5, "AUTO"]:
        if level == "AUTO":
            holder.molod.lod_mode = "AUTO"
        else:
            holder.molod.render_level = float(level)
        frame = scene.render(view, projection, size)
        stats = frame["stats"]
        drawn = frame["colour"][..., 3] > 0
        # the lone atom is itself at every level: the traced disc, its front at its depth
        lone_drawn = drawn & window & (frame["depth"] < behind_lone)
        assert lone_drawn.sum() == pytest.approx(lone_disc.sum(), rel=0.03), level
        assert (lone_drawn == lone_disc)[window].mean() > 0.99, level
        centre = np.unravel_index(np.argmin(np.where(lone_disc, traced, np.inf)), traced.shape)
        assert frame["depth"][centre] == pytest.approx(traced[centre], abs=0.01 * SCALE)
        # the full pages are drawn too, at every level (a coarse level's spheres, centred
        # on their atoms, cover the cubes' centres)
        assert all(drawn[pixel] for pixel in cube_pixels), level
        assert stats["pages_visible"] == 3 and stats["pages_overflow"] == 0
        if level == "AUTO":  # error 0 at every level: the lone page takes the coarsest
            assert stats["points_drawn_per_level"].get(str(top), 0) >= 1
        else:  # every page at the finer level of its pair (the lone page's is itself)
            assert stats["points_selected"] == int(dataset.counts[:, int(level)].sum())
    # a static camera uploads nothing; the three pages stay in their slots
    again = scene.render(view, projection, size)["stats"]
    assert again["pages_uploaded"] == 0 and again["pages_resident"] == 3
    # a budget of one slot: the nearest page (the lone atom) keeps it, the cubes are drawn
    # from the overview, one sphere each
    holder.molod.lod_mode = "MANUAL"
    holder.molod.render_level = 0.0
    holder.molod.gpu_budget_mb = 1.5  # one slot: the finest level and its order
    frame = scene.render(view, projection, size)
    stats = frame["stats"]
    assert stats["slots"] == 1 and stats["pages_overflow"] == 2
    assert stats["points_drawn_per_level"]["0"] == 1 and stats["points_selected"] == 3
    lone_drawn = (frame["colour"][..., 3] > 0) & window & (frame["depth"] < behind_lone)
    assert lone_drawn.sum() == pytest.approx(lone_disc.sum(), rel=0.03)
