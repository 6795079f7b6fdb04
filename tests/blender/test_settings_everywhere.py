"""Each render setting has one range everywhere (issue 29), in the bpy wheel: the Blender
property has the table's (core.settings) name, default, range and choices; the command line
takes the table's bounds, renders at exactly them and refuses what lies just beyond in one
line; and the panels show a mode's, a style's and an effect's settings as the table says."""

from types import SimpleNamespace

import numpy as np
import pytest

from blender_scene import Scene, atoms_lod
from molod_addon import cli
from molod_addon.core import settings as table
from molod_addon.core.settings import SETTINGS

PREFIX = "molod: error: python -m molod_addon: "
FLAGGED_NUMBERS = [s for s in SETTINGS if s.flag and s.kind in ("FLOAT", "INT")]
FLAGGED_CHOICES = [s for s in SETTINGS if s.flag and s.kind == "ENUM"]
#: What Blender's properties take where they are given no bound (FLT_MAX, INT_MAX).
UNBOUNDED = {"FLOAT": (-3.4028234663852886e38, 3.4028234663852886e38),
             "INT": (-2**31, 2**31 - 1)}


def _property(setting):
    """The Blender property (its bl_rna) of a setting of the table."""
    from molod_addon.blender import properties

    holder = {"DATA_SET": properties.MolodDatasetSettings,
              "SCENE": properties.MolodSceneSettings}[setting.holder]
    return holder.bl_rna.properties[setting.name]


def _float32(value):
    return float(np.float32(value))


@pytest.fixture
def registered():
    Scene()


@pytest.mark.parametrize("setting", SETTINGS, ids=lambda s: s.name)
def test_the_blender_property_is_the_tables(registered, setting):
    prop = _property(setting)
    assert prop.type == {"BOOL": "BOOLEAN"}.get(setting.kind, setting.kind)
    assert (prop.name, prop.description) == (setting.label, setting.description)
    if setting.kind == "ENUM":
        assert prop.default == setting.default
        assert [(i.identifier, i.name, i.description) for i in prop.enum_items] == list(
            setting.items)
        return
    if setting.kind == "BOOL":
        assert prop.default is setting.default
        return
    low, high = UNBOUNDED[setting.kind]
    low = low if setting.minimum is None else setting.minimum
    high = high if setting.maximum is None else setting.maximum
    as_stored = _float32 if setting.kind == "FLOAT" else int
    assert (prop.hard_min, prop.hard_max) == (as_stored(low), as_stored(high))
    assert prop.default == as_stored(setting.default)
    fraction = setting.slider and (setting.minimum, setting.maximum) == (0.0, 1.0)
    assert prop.subtype == ("FACTOR" if fraction else "NONE")


def _parsed(tmp_path, *arguments):
    return cli.parse_arguments(["render", str(tmp_path / "any.lod"), "-o",
                                str(tmp_path / "x.png"), *map(str, arguments)])


def _just_outside(setting, end):
    """A value a little beyond the `end` ("minimum" or "maximum") of `setting`'s range."""
    bound = getattr(setting, end)
    step = 1 if setting.kind == "INT" else 1e-3 * max(abs(bound), 1)
    return bound - step if end == "minimum" else bound + step


@pytest.mark.parametrize("end", ["minimum", "maximum"])
@pytest.mark.parametrize("setting", FLAGGED_NUMBERS, ids=lambda s: s.name)
def test_the_command_line_refuses_just_beyond_the_range_in_one_line(tmp_path, capsys, setting,
                                                                   end):
    value = _just_outside(setting, end)
    with pytest.raises(SystemExit) as exit:
        _parsed(tmp_path, setting.flag, value)
    assert exit.value.code == 2
    assert capsys.readouterr().err.splitlines() == [
        PREFIX + f"{setting.flag} must be within {setting.minimum:g}..{setting.maximum:g} "
                 f"(got {value:g})"]


@pytest.mark.parametrize("setting", FLAGGED_CHOICES, ids=lambda s: s.name)
def test_the_command_line_offers_the_propertys_choices(tmp_path, capsys, setting):
    for identifier, _, _ in setting.items:
        for typed in (identifier.lower(), identifier):
            assert getattr(_parsed(tmp_path, setting.flag, typed), setting.name) == \
                identifier.lower()
    with pytest.raises(SystemExit):
        _parsed(tmp_path, setting.flag, "unknown")
    [line] = capsys.readouterr().err.splitlines()
    assert line.startswith(f"molod: error: python -m molod_addon render: argument "
                           f"{setting.flag}: invalid choice: 'unknown'")


@pytest.mark.parametrize("end", ["minimum", "maximum"])
def test_the_command_line_renders_every_setting_at_exactly_its_bounds(tmp_path, end):
    import bpy

    lod = atoms_lod(tmp_path / "one.lod", [[0, 0, 0]])
    bounds = [(s, getattr(s, end)) for s in FLAGGED_NUMBERS]
    arguments = [str(a) for s, bound in bounds for a in (s.flag, bound)]
    # every flag of a choice or a switch given too, at the minimum
    switched = [s for s in SETTINGS if s.flag and s.kind == "BOOL"] if end == "minimum" else []
    arguments += [s.flag for s in switched]
    arguments += ["--style", "surface", "--colour", "chain", "--overlay", "level"]
    assert cli.main(["render", str(lod), "-o", str(tmp_path / "x.png"), "--width", "64",
                     "--height", "48", *arguments]) == 0
    assert (tmp_path / "x.png").read_bytes()[:4] == b"\x89PNG"
    [holder] = [obj for obj in bpy.data.objects if obj.molod.lod_path]
    drawn = {"DATA_SET": holder.molod, "SCENE": bpy.context.scene.molod}
    for s, bound in bounds:
        as_stored = _float32 if s.kind == "FLOAT" else int
        assert getattr(drawn[s.holder], s.name) == as_stored(bound), s.name
    for s in SETTINGS:
        if s.flag and s.kind == "BOOL":  # a switch's flag turns it from its default
            expected = (not s.default) if s in switched else s.default
            assert getattr(drawn[s.holder], s.name) is expected, s.name
    assert (holder.molod.style, holder.molod.colour_scheme, holder.molod.debug_overlay) == (
        "SURFACE", "CHAIN", "LEVEL")


@pytest.mark.parametrize("value", ["0.01", "1000"])
def test_an_error_budget_the_property_would_clamp_is_refused_not_drawn_at_the_clamp(
        tmp_path, capsys, value):
    # the command line took 0.01..1000 while the property clamped to 0.05..64: --error-pixels
    # 0.01 drew at 0.05 without a word
    with pytest.raises(SystemExit):
        _parsed(tmp_path, "--error-pixels", value)
    assert capsys.readouterr().err.splitlines() == [
        PREFIX + f"--error-pixels must be within 0.05..64 (got {float(value):g})"]
    prop = _property(table.setting("error_pixels"))
    assert (prop.hard_min, prop.hard_max) == (_float32(0.05), 64.0)


class _Layout:
    """A stand-in for a panel's layout that records the properties drawn: ``"(name)"`` where
    greyed, ``"name slider"`` where drawn as a slider (asked for, or a fraction's)."""

    def __init__(self, drawn, active=True):
        self.drawn, self.active = drawn, active
        self.use_property_split = False

    def row(self, align=False):
        return _Layout(self.drawn, self.active)

    column = row

    def label(self, text="", icon="NONE"):
        pass

    def prop(self, data, name, text=None, slider=False):
        assert name in data.bl_rna.properties, name
        if slider or data.bl_rna.properties[name].subtype == "FACTOR":
            name = f"{name} slider"
        self.drawn.append(name if self.active else f"({name})")

    def operator(self, idname, text="", icon="NONE"):
        pass


def _lod_panel(obj):
    from molod_addon.blender import ui

    drawn = []
    context = SimpleNamespace(active_object=obj, region_data=None)
    ui.MOLOD_PT_level_of_detail.draw(SimpleNamespace(layout=_Layout(drawn)), context)
    return drawn


@pytest.mark.parametrize("mode, shown", [
    ("AUTO", ["error_pixels"]),
    ("MANUAL", ["render_level slider"]),
    ("DISTANCE", ["distance_threshold", "distance_tolerance"]),
    ("FRAMERATE", ["target_fps", "framerate_floor"]),
])
@pytest.mark.parametrize("style, of_style", [("SPHERES", []),
                                             ("SURFACE", ["sharpness", "mesh_spacing"])])
def test_the_level_of_detail_panel_shows_the_modes_and_the_styles_settings(
        registered, mode, shown, style, of_style):
    import bpy

    obj = bpy.data.objects.new("data set", None)
    obj.molod.lod_mode, obj.molod.style = mode, style
    assert _lod_panel(obj) == ["lod_mode", "basic_level", *shown, "gpu_budget_mb", "style",
                               *of_style, "frustum_culling", "occlusion_culling",
                               "debug_overlay"]


@pytest.mark.parametrize("switched_on", [False, True])
@pytest.mark.parametrize("focus", ["CURSOR", "DISTANCE"])
def test_the_effects_panel_greys_what_is_off_and_shows_the_focus_distance_when_chosen(
        registered, switched_on, focus):
    import bpy

    from molod_addon.blender import ui

    settings = bpy.context.scene.molod
    settings.ambient_occlusion = settings.edges = settings.viewport_dof = switched_on
    settings.viewport_dof_focus = focus
    drawn = []
    context = SimpleNamespace(scene=bpy.context.scene, region_data=None)
    ui.MOLOD_PT_effects.draw(SimpleNamespace(layout=_Layout(drawn)), context)
    on = (lambda name: name) if switched_on else (lambda name: f"({name})")
    distance = [on("viewport_dof_distance")] if focus == "DISTANCE" else []
    assert drawn == [
        "ambient_occlusion", on("ao_radius"), on("ao_intensity"),
        "edges", *map(on, ["edge_depth_jump", "edge_jump_pixels", "outline_width",
                           "outline_strength slider", "depth_cue slider", "halo_width",
                           "halo_strength slider", "edge_full_height"]),
        "viewport_dof", on("viewport_dof_focus"), *distance, on("viewport_dof_fstop"),
        "dof_max_coc"]
