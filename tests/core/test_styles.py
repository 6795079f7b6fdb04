"""A render style is one record (core/styles.py) plus the pass that draws it and its Blender
side (tests/blender/test_blender_styles.py checks that every style has one): every style has its
pass, and no other module names a style's id, so that a new style needs no search for the
places that compare it. Read from the source with ast, as tests/core/test_layers.py does."""

import ast
import inspect
import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from molod_addon.core import styles
from molod_addon.core.styles import STYLES
from molod_addon.render.passes import PASSES, STYLE_PASSES

from conftest import ROOT

ADDON = ROOT / "molod_addon"
#: Where the Blender side of every style lives (BLENDER_STYLES).
BLENDER_STYLES_MODULE = ADDON / "blender" / "styles.py"


def test_every_style_has_the_pass_that_draws_it():
    assert list(STYLE_PASSES) == list(STYLES)
    for name, kind in STYLE_PASSES.items():
        assert kind in PASSES and kind.style == name


def _own_modules():
    """The modules that may name a style's id: its record's, its pass's, its Blender side's,
    and the settings table, whose rows say which style a setting belongs to."""
    passes = {Path(inspect.getsourcefile(kind)) for kind in STYLE_PASSES.values()}
    return {Path(inspect.getsourcefile(styles)), BLENDER_STYLES_MODULE,
            ADDON / "core" / "settings.py"} | passes


def _style_ids(source, ids):
    """(line, id) of every string in `source` that is one of `ids`, but those naming a
    module's objects in ``__all__`` (a program spec may share a style's name)."""
    tree = ast.parse(source)
    exported = {id(node) for statement in ast.walk(tree)
                if isinstance(statement, ast.Assign)
                and any(getattr(name, "id", None) == "__all__" for name in statement.targets)
                for node in ast.walk(statement.value)}
    return [(node.lineno, node.value) for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and node.value in ids
            and id(node) not in exported]


@pytest.mark.parametrize("path", sorted(set(ADDON.rglob("*.py")) - _own_modules()),
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_only_a_styles_own_modules_name_its_id(path):
    assert _style_ids(path.read_text(), STYLES) == []


def test_the_check_finds_a_style_named_elsewhere():
    # the check must be able to fail: a panel that compares the style, and a default
    panel = ('__all__ = ["SURFACE"]\n\n\ndef draw(settings):\n'
             '    if settings.style == "SURFACE":\n        return "SPHERES"\n')
    assert _style_ids(panel, STYLES) == [(5, "SURFACE"), (6, "SPHERES")]
    assert all(path.is_file() for path in _own_modules())


def test_the_surface_reaches_as_far_as_a_points_influence_sphere():
    # a point adds 1/32 of the iso-value e^-s where exp(-s d^2 / r^2) = e^-s / 32:
    # d = r sqrt(1 + ln 32 / s), 1.8195 radii at the default s = 1.5
    item = SimpleNamespace(sharpness=1.5)
    assert STYLES["SURFACE"].reach_in_radii(item) == pytest.approx(
        math.sqrt(1 + math.log(32) / 1.5), rel=1e-12)
    assert STYLES["SURFACE"].reach_in_radii(item) == pytest.approx(1.8195, abs=1e-4)
    assert STYLES["SPHERES"].reach_in_radii(item) == 1.0
    assert (STYLES["SPHERES"].error_scale, STYLES["SURFACE"].error_scale) == (1.0, 2.5)
