"""Ambient occlusion and edges on real pixels (MOLOD engine, llvmpipe): the obscurance shades
the inside of a bowl of atoms and leaves a flat sheet and the outside of a ball alone, means the
same at two zooms, and works for the surface too; outlines appear only where depth jumps, grow
with the jump, and halos shade what lies just behind a silhouette."""

import numpy as np
import pytest

from blender_scene import Scene, atoms_lod, camera_at, perspective

SIZE = (128, 128)
SCALE = 0.01  # Blender units per Å, as the add-on places data sets
PROJECTION = perspective(np.radians(40), 1.0, 0.1, 10.0)


def _sheet(half=30.0, z=0.0, spacing=1.0, x_min=None, x_max=None):
    x = np.arange(-half if x_min is None else x_min, (half if x_max is None else x_max) + 1e-6,
                  spacing)
    y = np.arange(-half, half + 1e-6, spacing)
    x, y = np.meshgrid(x, y)
    return np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], axis=1)


def _shell(radius, spacing=1.2, lower_half=False):
    """Atoms spread evenly over a sphere (a Fibonacci lattice); its lower half only, a bowl
    open towards +z, with `lower_half`."""
    n = int(4 * np.pi * radius**2 / spacing**2)
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    ring = np.sqrt(1 - z**2)
    angle = np.pi * (1 + 5**0.5) * i
    points = radius * np.stack([ring * np.cos(angle), ring * np.sin(angle), z], axis=1)
    return points[points[:, 2] <= 0] if lower_half else points


def _render(lod, distance, style="SPHERES", **effects):
    """The frame of `lod` seen from `distance` Å along +z, with scene settings `effects`."""
    scene = Scene()
    scene.add(lod, scale=SCALE, style=style)
    if effects.get("edges"):
        # the lines by the jump in Å and the widths as set at this size, without the depth
        # cue: what these tests measure (tests/render/test_first_picture.py: the defaults)
        effects = {"edge_jump_pixels": 0.0, "edge_full_height": SIZE[1], "depth_cue": 0.0,
                   **effects}
    for name, value in effects.items():
        setattr(scene.scene.molod, name, value)
    return scene.render(camera_at(distance * SCALE), PROJECTION, SIZE)


def _luminance(frame):
    return frame["colour"][..., :3].mean(axis=-1)


def _central(radius_pixels):
    y, x = np.mgrid[:SIZE[1], :SIZE[0]] + 0.5
    return np.hypot(x - SIZE[0] / 2, y - SIZE[1] / 2) < radius_pixels


def _shading(lod, distance, disc_pixels, style="SPHERES", radius=20.0):
    """Mean of the ambient-occluded over the plain luminance in a central disc."""
    plain = _luminance(_render(lod, distance, style))
    shaded = _luminance(_render(lod, distance, style, ambient_occlusion=True,
                                ao_radius=radius))
    disc = _central(disc_pixels)
    assert plain[disc].min() > 0.05  # the disc shows the data set
    return float((shaded[disc] / plain[disc]).mean())


@pytest.fixture(scope="module")
def bowl(tmp_path_factory):
    return atoms_lod(tmp_path_factory.mktemp("ao") / "bowl.lod", _shell(20.0, lower_half=True))


def test_ambient_occlusion_shades_the_inside_of_a_bowl_and_not_a_sheet_or_a_ball(
        bowl, tmp_path):
    sheet = atoms_lod(tmp_path / "sheet.lod", _sheet())
    ball = atoms_lod(tmp_path / "ball.lod", _shell(20.0))
    assert _shading(bowl, 90.0, 30) < 0.75  # the concave inside, seen from above
    assert _shading(sheet, 90.0, 40) > 0.97  # flat, face on
    assert _shading(ball, 90.0, 30) > 0.95  # convex: nothing above its tangent planes


def test_the_ambient_occlusion_radius_means_the_same_at_two_zooms(bowl):
    # the bowl's inside spans 55 % of the image height at 90 Å and half that at 180 Å
    near, far = _shading(bowl, 90.0, 30), _shading(bowl, 180.0, 15)
    assert near < 0.75 and abs(near - far) < 0.06, (near, far)


def test_ambient_occlusion_shades_the_gaussian_surface_alike(bowl):
    spheres = _shading(bowl, 90.0, 30)
    surface = _shading(bowl, 90.0, 30, style="SURFACE")
    assert surface < 0.75 and abs(surface - spheres) < 0.1, (surface, spheres)


def test_ambient_occlusion_keeps_alpha_and_leaves_empty_film_alone(bowl):
    plain = _render(bowl, 90.0)
    shaded = _render(bowl, 90.0, ambient_occlusion=True, ao_radius=10.0)
    np.testing.assert_array_equal(shaded["colour"][..., 3], plain["colour"][..., 3])
    empty = plain["colour"][..., 3] == 0
    assert empty.any() and not shaded["colour"][empty].any()
    np.testing.assert_array_equal(shaded["depth"], plain["depth"])


def _strip_frames(tmp_path, height, **edges):
    """A sheet with a 12 Å wide strip of atoms `height` Å above it (at x ≥ 0), seen from
    above, without and with edges."""
    atoms = np.concatenate([_sheet(), _sheet(z=height, x_min=0.0, x_max=12.0)])
    lod = atoms_lod(tmp_path / f"strip{height:g}.lod", atoms)
    plain = _render(lod, 100.0)
    drawn = _render(lod, 100.0, edges=True, **edges)
    rows = slice(SIZE[1] // 2 - 10, SIZE[1] // 2 + 10)
    ratio = (_luminance(drawn) / np.maximum(_luminance(plain), 1e-6))[rows].mean(axis=0)
    return plain, drawn, ratio


def _strip_columns(plain):
    """The middle row's columns where the strip is: nearer than the sheet."""
    depth = plain["depth"][SIZE[1] // 2]
    return np.flatnonzero(depth < depth[SIZE[0] // 4] - 0.02)  # nearer than the sheet


def test_outlines_are_drawn_only_where_depth_jumps_and_grow_with_the_jump(tmp_path):
    widths = {}
    for height in (2.5, 6.0, 20.0):
        plain, _, ratio = _strip_frames(tmp_path, height, outline_width=3.0,
                                        outline_strength=1.0, halo_width=0.0)
        strip = _strip_columns(plain)
        left, right = strip.min(), strip.max()
        widths[height] = int((ratio[left:right + 1] < 0.5).sum())
        # far from the strip, the sheet (and the strip's middle) are as without edges
        assert np.all(ratio[20:left - 4] > 0.995), height
        assert np.all(ratio[left + 6:right - 5] > 0.995), height
    # a step of 0.8 Å between the surfaces draws nothing; 4.3 – 6 Å (the strip's rim curves
    # up from its atoms' equator) one or two pixels on each side; 18.3 Å (beyond four times
    # the 2 Å depth jump) the full three on each side
    assert widths[2.5] == 0
    assert 2 <= widths[6.0] <= 4 < widths[20.0] <= 7
    assert widths[20.0] >= 5


def test_a_sloping_sheet_gets_no_outline_inside(tmp_path):
    sheet = _sheet(half=20.0)
    tilt = np.radians(50)
    sloping = sheet @ np.array([[np.cos(tilt), 0, np.sin(tilt)], [0, 1, 0],
                                [-np.sin(tilt), 0, np.cos(tilt)]]).T
    lod = atoms_lod(tmp_path / "sloping.lod", sloping)
    plain = _luminance(_render(lod, 100.0))
    drawn = _luminance(_render(lod, 100.0, edges=True, outline_strength=1.0,
                               halo_strength=1.0))
    inside = _central(20)
    assert plain[inside].min() > 0.05
    assert np.all(drawn[inside] > 0.99 * plain[inside])


def test_the_silhouette_against_empty_film_is_outlined(tmp_path):
    plain, drawn, _ = _strip_frames(tmp_path, 20.0, outline_width=2.0, outline_strength=1.0,
                                    halo_width=0.0)
    covered = plain["colour"][..., 3] > 0.99
    row = SIZE[1] // 2
    edge = np.flatnonzero(covered[row])[[0, -1]]
    lum = _luminance(drawn)[row]
    assert lum[edge[0]] < 0.05 and lum[edge[1]] < 0.05  # the outermost pixels are dark
    assert lum[edge[0] + 4] > 0.1  # and two pixels of line only


def test_halos_shade_what_lies_just_behind_a_silhouette_and_fade(tmp_path):
    plain, _, ratio = _strip_frames(tmp_path, 20.0, outline_width=0.0, halo_width=6.0,
                                    halo_strength=1.0)
    strip = _strip_columns(plain)
    left, right = strip.min(), strip.max()
    assert np.all(ratio[strip[2:-2]] > 0.995)  # the strip itself is not darkened
    beside = ratio[left - 8:left][::-1]  # from the strip outwards
    assert beside[0] < 0.3  # just behind the silhouette: dark
    assert np.all(np.diff(beside[:6]) > 0)  # fading ...
    assert beside[7] > 0.99  # ... to nothing beyond the halo's width
    assert ratio[right + 1] < 0.3
