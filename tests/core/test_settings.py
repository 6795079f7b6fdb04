"""The table of render settings (core.settings) itself, without Blender: each setting is
described whole and once, and agrees with the core code that uses it (that every layer has
the table's range is tests/blender/test_settings_everywhere.py)."""

import dataclasses
import doctest
import math

import pytest

from molod_addon.core import settings as settings_module
from molod_addon.core.colouring import COARSE_RULES, SCHEMES
from molod_addon.core.frame import DrawItem
from molod_addon.core.styles import STYLES
from molod_addon.core.lod import MODES, LodSettings
from molod_addon.core.settings import (HOLDERS, KINDS, SETTINGS, UNITS, belonging_to, held_by,
                                       setting, shown)
from preprocess.lodparts import N_LEVELS

NUMBERS = [s for s in SETTINGS if s.kind in ("FLOAT", "INT")]
#: Settings that are lengths (in Å, or on screen in pixels), by what their names say.
LENGTH_WORDS = ("distance", "threshold", "tolerance", "radius", "spacing", "jump", "width",
                "pixels", "coc")


def _ids(settings):
    return [s.name for s in settings]


def test_names_are_unique_and_every_setting_is_whole():
    assert len({s.name for s in SETTINGS}) == len(SETTINGS)
    for s in SETTINGS:
        assert s.holder in HOLDERS and s.kind in KINDS, s.name
        assert s.label and s.description and s.label[0].isupper(), s.name
        assert not s.description.endswith("."), s.name  # Blender's tooltip adds the full stop


@pytest.mark.parametrize("item", NUMBERS, ids=_ids(NUMBERS))
def test_a_number_has_a_unit_and_its_default_lies_within_its_range(item):
    number = float if item.kind == "FLOAT" else int
    assert item.unit in UNITS
    assert type(item.default) is number and type(item.minimum) is number
    assert item.maximum is None or type(item.maximum) is number
    assert item.minimum <= item.default <= (math.inf if item.maximum is None else item.maximum)
    assert not item.items
    if item.unit:  # the UI shows it: "Error (px)", "Target FPS"
        assert item.unit.lower() in item.label.lower()


@pytest.mark.parametrize("item", [s for s in NUMBERS if any(w in s.name for w in LENGTH_WORDS)],
                         ids=lambda s: s.name)
def test_a_length_has_its_unit(item):
    assert item.unit in ("Å", "px")


def test_a_setting_the_command_line_takes_has_a_finite_range_and_a_flag_of_its_own():
    flagged = [s for s in SETTINGS if s.flag]
    assert len({s.flag for s in flagged}) == len(flagged)
    for s in flagged:
        assert s.flag.startswith("--") and s.flag == s.flag.lower(), s.name
        if s.kind in ("FLOAT", "INT"):
            assert math.isfinite(s.minimum) and math.isfinite(s.maximum), s.name


def test_a_choice_has_items_and_its_default_is_one_of_them():
    for s in SETTINGS:
        if s.kind == "ENUM":
            identifiers = [identifier for identifier, _, _ in s.items]
            assert len(set(identifiers)) == len(identifiers) and s.default in identifiers
            assert all(label and description for _, label, description in s.items), s.name
            assert s.unit is s.minimum is s.maximum is None, s.name
        else:
            assert not s.items, s.name


def test_the_choices_are_those_the_core_draws():
    assert [i for i, _, _ in setting("lod_mode").items] == list(MODES)
    assert [i for i, _, _ in setting("colour_scheme").items] == list(SCHEMES)
    assert [i for i, _, _ in setting("coarse_colour").items] == list(COARSE_RULES)
    assert [i for i, _, _ in setting("style").items] == list(STYLES)


def test_the_levels_are_those_of_a_lod_file():
    for name in ("basic_level", "render_level"):
        assert (setting(name).minimum, setting(name).maximum) == (0, N_LEVELS - 1)


def test_the_core_dataclasses_default_to_the_tables_defaults():
    # LodSettings() and DrawItem(...) are what code that sets no property draws with
    lod = {"mode": "lod_mode", "basic_level": "basic_level", "render_level": "render_level",
           "error_pixels": "error_pixels", "distance_threshold": "distance_threshold",
           "distance_tolerance": "distance_tolerance", "target_fps": "target_fps",
           "framerate_floor": "framerate_floor"}
    for field, name in lod.items():
        assert getattr(LodSettings(), field) == setting(name).default, field
    item = {"colour_scheme": "colour_scheme", "coarse_colour": "coarse_colour",
            "gpu_budget_mb": "gpu_budget_mb", "overlay": "debug_overlay",
            "cull": "frustum_culling", "occlusion": "occlusion_culling", "style": "style",
            "sharpness": "sharpness"}
    defaults = {f.name: f.default for f in dataclasses.fields(DrawItem)}
    for field, name in item.items():
        assert defaults[field] == setting(name).default, field


def test_a_setting_belongs_to_a_choice_or_an_effect_of_its_own_holder():
    for s in SETTINGS:
        for owner, value in s.belongs_to:
            of = setting(owner)
            assert of.holder == s.holder, s.name
            if of.kind == "ENUM":
                assert value in [identifier for identifier, _, _ in of.items], s.name
            else:
                assert of.kind == "BOOL" and value is True, s.name


class _Values:
    def __init__(self, **values):
        self.__dict__.update({s.name: s.default for s in SETTINGS}, **values)


@pytest.mark.parametrize("mode, names", [
    ("AUTO", ["error_pixels"]),
    ("MANUAL", ["render_level"]),
    ("DISTANCE", ["distance_threshold", "distance_tolerance"]),
    ("FRAMERATE", ["target_fps", "framerate_floor"]),
])
def test_panels_show_the_parameters_of_the_mode_chosen(mode, names):
    values = _Values(lod_mode=mode)
    assert [s.name for s in belonging_to("lod_mode") if shown(s, values)] == names


def test_an_effect_off_shows_its_parameters_and_a_focus_hides_the_others():
    off = _Values(viewport_dof=False, viewport_dof_focus="CURSOR")
    assert [s.name for s in belonging_to("viewport_dof") if shown(s, off)] == [
        "viewport_dof_focus", "viewport_dof_fstop"]
    at_distance = _Values(viewport_dof=False, viewport_dof_focus="DISTANCE")
    assert [s.name for s in belonging_to("viewport_dof") if shown(s, at_distance)] == [
        "viewport_dof_focus", "viewport_dof_distance", "viewport_dof_fstop"]
    assert [s.name for s in belonging_to("style") if shown(s, _Values(style="SPHERES"))] == []
    assert [s.name for s in belonging_to("style") if shown(s, _Values(style="SURFACE"))] == [
        "sharpness", "mesh_spacing"]


def test_the_holders_split_the_table():
    assert sorted(_ids(held_by("DATA_SET")) + _ids(held_by("SCENE"))) == sorted(_ids(SETTINGS))
    with pytest.raises(ValueError, match="unknown holder 'OBJECT'"):
        held_by("OBJECT")
    with pytest.raises(KeyError, match="no render setting 'pixel_error'"):
        setting("pixel_error")


def test_the_examples_in_the_docstrings_run():
    assert doctest.testmod(settings_module).failed == 0
