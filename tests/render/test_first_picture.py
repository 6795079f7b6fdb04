"""The first picture a user gets (issue 30, item 3), on real pixels (MOLOD engine, llvmpipe):
a fresh scene draws ambient occlusion and edges and colours by chain; the edges of a small
render of a whole capsid outline it without muddying it; copies side by side differ in colour;
the far copies of a crowd are darker than the near ones."""

import numpy as np

from blender_scene import Scene, camera_at, perspective

from molod_addon.core.dataset import Dataset

SCALE = 0.01  # Blender units per Å, as the add-on places data sets
SMALL = (640, 360)


def _luminance(frame):
    """Linear luminance of a premultiplied frame, (h, w)."""
    return frame["colour"][..., :3] @ np.array([0.2126, 0.7152, 0.0722])


def _lab(linear):
    """CIELAB (D65) of linear-light RGB, (..., 3)."""
    matrix = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722],
                       [0.0193, 0.1192, 0.9505]])
    xyz = linear @ matrix.T / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]),
                     200 * (f[..., 1] - f[..., 2])], -1)


def _whole_view(lod, size, copies=1):
    """A camera on +z that holds `copies` copies of `lod` side by side along x (world units),
    and its projection for `size`; the copies' spacing (Å)."""
    low, high = Dataset(lod).atom_bounds()
    spacing = high - low
    middle = (low + high) / 2 + np.array([(copies - 1) * spacing[0] / 2, 0.0, 0.0])
    half_height = max(spacing[1] / 2, copies * spacing[0] / 2 * size[1] / size[0]) * 1.05
    distance = half_height / np.tan(np.radians(20)) + spacing[2] / 2
    view = camera_at((middle[2] + distance) * SCALE, middle[0] * SCALE, middle[1] * SCALE)
    projection = perspective(np.radians(40), size[0] / size[1], 0.1,
                             (distance + spacing[2]) * SCALE)
    return view, projection, spacing


def _fresh(lod, copies=1, spacing=None, **effects):
    """A scene with the defaults a user gets, `copies` data sets of `lod` side by side."""
    scene = Scene(plain=False)
    for k in range(copies):
        scene.add(lod, scale=SCALE, location=(k * spacing[0] * SCALE if k else 0.0, 0, 0))
    for name, value in effects.items():
        setattr(scene.scene.molod, name, value)
    return scene


def test_a_fresh_scene_draws_ambient_occlusion_and_edges_by_chain(lod_1f2n):
    view, projection, spacing = _whole_view(lod_1f2n, (320, 180))
    scene = _fresh(lod_1f2n)
    holder = scene.scene.objects[lod_1f2n.stem]
    assert scene.scene.molod.ambient_occlusion and scene.scene.molod.edges
    assert holder.molod.colour_scheme == "CHAIN"
    shaded = _luminance(scene.render(view, projection, (320, 180)))
    scene.scene.molod.ambient_occlusion = scene.scene.molod.edges = False
    plain = scene.render(view, projection, (320, 180))
    molecule = plain["colour"][..., 3] > 0.5
    assert molecule.mean() > 0.2
    # the capsid's grooves and the gaps between its proteins are shaded
    assert shaded[molecule].mean() < 0.9 * _luminance(plain)[molecule].mean()
    # by chain: the capsid shows many hues, not one element mauve (CIELAB chroma)
    lab = _lab(np.clip(plain["colour"][..., :3][molecule], 0, 1))
    assert np.hypot(lab[:, 1], lab[:, 2]).std() > 15


def test_the_edges_of_a_small_render_of_a_whole_capsid_do_not_muddy_it(lod_1f2n):
    # 640×360, the whole capsid (283,800 atoms, 1-2 Å a pixel): the steps between atoms are
    # under the jump that draws; the silhouette and the gaps between proteins are outlined
    view, projection, _ = _whole_view(lod_1f2n, SMALL)
    scene = _fresh(lod_1f2n, ambient_occlusion=False, depth_cue=0.0)
    edged = _luminance(scene.render(view, projection, SMALL))
    scene.scene.molod.edges = False
    plain_frame = scene.render(view, projection, SMALL)
    plain = _luminance(plain_frame)
    molecule = plain_frame["colour"][..., 3] > 0.5
    darkened = edged[molecule] < 0.9 * plain[molecule]
    # main's edges (a jump of 2 Å, 2 px outlines and 4 px halos at every size) darkened
    # most of the capsid at this size (bench/bench_look.py: "edges as they were")
    assert 0.005 < darkened.mean() < 0.15, darkened.mean()


def test_copies_side_by_side_differ_in_colour(lod_1f2n):
    size = (480, 180)
    view, projection, spacing = _whole_view(lod_1f2n, size, copies=2)
    frame = _fresh(lod_1f2n, copies=2, spacing=spacing, ambient_occlusion=False,
                   edges=False).render(view, projection, size)
    colour, alpha = frame["colour"][..., :3], frame["colour"][..., 3]
    halves = []
    for part in (slice(0, size[0] // 2), slice(size[0] // 2, size[0])):
        shown = alpha[:, part] > 0.5
        assert shown.mean() > 0.2  # each half shows one copy
        halves.append(_lab(np.clip(colour[:, part][shown].mean(axis=0), 0, 1)))
    # their mean colours differ clearly (ΔE*ab; 2.3 is a just noticeable difference)
    assert np.linalg.norm(halves[0] - halves[1]) > 10


def test_far_copies_are_darker_than_near_ones(lod_1f2n):
    # two copies, the second one capsid to the side and three behind: the depth cue darkens
    # it against the near one, which it leaves almost as it is
    size = (480, 180)
    view, _, spacing = _whole_view(lod_1f2n, size, copies=2)
    projection = perspective(np.radians(40), size[0] / size[1], 0.1, 100.0)
    scene = _fresh(lod_1f2n, copies=2, spacing=spacing, ambient_occlusion=False)
    far_holder = [o for o in scene.scene.objects if o.type == "EMPTY"][1]
    far_holder.location.z = -3 * spacing[2] * SCALE
    scene.scene.molod.outline_strength = scene.scene.molod.halo_strength = 0.0
    cued = scene.render(view, projection, size)
    scene.scene.molod.depth_cue = 0.0
    plain = scene.render(view, projection, size)
    ratios = []
    for part in (slice(0, size[0] // 2), slice(size[0] // 2, size[0])):
        shown = plain["colour"][:, part, 3] > 0.5
        assert shown.mean() > 0.02
        ratios.append(_luminance(cued)[:, part][shown].mean() /
                      _luminance(plain)[:, part][shown].mean())
    near, far = ratios
    assert near > 0.85 and far < near - 0.15, ratios
