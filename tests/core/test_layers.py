"""The add-on's three layers import only downwards: core/ (numpy) < render/ (gpu) < blender/
(bpy) < the command line at the top, and no modules import each other in a circle. Read from
the source with ast, so that an import inside a function counts as much as one at the top of
a module."""

import ast

import pytest

from conftest import ROOT
from imports import circle, import_graph, module_sources

ADDON = ROOT / "molod_addon"
# what each layer may not import, of Blender's modules
FORBIDDEN = {"core": {"bpy", "gpu", "mathutils", "gpu_extras", "bl_math", "bmesh"},
             "render": {"bpy", "bmesh"}, "blender": set(), "top": set()}
RANK = {"core": 0, "render": 1, "blender": 2, "top": 3}


def _layer(path):
    parts = path.relative_to(ADDON).parts
    return parts[0] if len(parts) > 1 else "top"


def _imports(source, package):
    """(line, absolute module name) of every import in `source`, a module of `package`
    (a list of names)."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            yield node.lineno, module
            for alias in node.names:  # "from . import scene" names a module too
                yield node.lineno, f"{module}.{alias.name}"


def _wrong_imports(source, layer, package):
    wrong = []
    for line, module in _imports(source, package):
        parts = module.split(".")
        if parts[0] in FORBIDDEN[layer]:
            wrong.append(f"line {line}: {module} (no {parts[0]} in {layer}/)")
        if parts[0] == "molod_addon":
            target = parts[1] if len(parts) > 1 and parts[1] in RANK else "top"
            if RANK[target] > RANK[layer]:
                wrong.append(f"line {line}: {module} ({layer}/ may not import {target}/)")
    return wrong


MODULES = sorted(ADDON.rglob("*.py"))


def test_every_module_lies_in_a_layer():
    assert {_layer(path) for path in MODULES} == set(RANK)
    assert len(MODULES) > 30


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_run_only_downwards(path):
    package = ["molod_addon", *path.relative_to(ADDON).parent.parts]
    assert _wrong_imports(path.read_text(), _layer(path), package) == []


def test_the_check_finds_imports_that_run_upwards():
    # the check must be able to fail: a core module importing bpy and the render layer
    # inside a function, a render module importing the Blender layer
    core = "import numpy\n\n\ndef f():\n    import bpy\n    from ..render import pages\n"
    assert _wrong_imports(core, "core", ["molod_addon", "core"]) == [
        "line 5: bpy (no bpy in core/)",
        "line 6: molod_addon.render (core/ may not import render/)",
        "line 6: molod_addon.render.pages (core/ may not import render/)"]
    render = "from ..blender import scene\nimport mathutils\n"
    assert _wrong_imports(render, "render", ["molod_addon", "render"]) == [
        "line 1: molod_addon.blender (render/ may not import blender/)",
        "line 1: molod_addon.blender.scene (render/ may not import blender/)"]


def test_no_modules_import_each_other_in_a_circle():
    assert circle(import_graph(module_sources(MODULES))) is None


def test_the_check_finds_a_circle_of_imports():
    # the check must be able to fail: scene importing colour_panel inside a function, and
    # colour_panel importing scene; their package's register() importing both is no circle
    package = ["molod_addon", "blender"]
    sources = {
        "molod_addon.blender": ("def register():\n    from . import colour_panel, scene\n",
                                package),
        "molod_addon.blender.scene": ("def items():\n    from .colour_panel import f\n",
                                      package),
        "molod_addon.blender.colour_panel": ("from . import scene as molod_scene\n", package)}
    assert circle(import_graph(sources)) == [
        "molod_addon.blender.colour_panel", "molod_addon.blender.scene",
        "molod_addon.blender.colour_panel"]
    sources["molod_addon.blender.scene"] = ("import numpy\n", package)
    assert circle(import_graph(sources)) is None
