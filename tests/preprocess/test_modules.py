"""The preprocessing's modules depend on one another in one direction: what the builds share
(lodparts) below the in-memory and out-of-core builds and the clustering, and build.py, which
decides between them, on top. No module imports another in a circle, nor a name another
keeps private (``_name``), so that each can change its inner workings alone."""

import ast

from conftest import ROOT
from imports import circle, import_graph, module_sources

MODULES = sorted((ROOT / "preprocess").rglob("*.py"))


def _private_imports(source, module):
    """``module: from X import _name`` for each private name `source` imports from another
    module of preprocess."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith(
                "preprocess")):
            found += [f"{module}: from {'.' * node.level}{node.module or ''} import {alias.name}"
                      for alias in node.names
                      if alias.name.startswith("_") and not alias.name.startswith("__")]
    return found


def test_no_modules_import_each_other_in_a_circle():
    assert circle(import_graph(module_sources(MODULES))) is None


def test_no_module_imports_what_another_keeps_private():
    found = [line for name, (source, _) in module_sources(MODULES).items()
             for line in _private_imports(source, name)]
    assert found == []


def test_the_checks_find_a_circle_and_a_private_name():
    # the checks must be able to fail: the circle build.py and outofcore.py once made
    package = ["preprocess"]
    sources = {"preprocess.build": ("def f():\n    from .outofcore import g\n", package),
               "preprocess.outofcore": ("from .build import _metadata\n", package)}
    assert circle(import_graph(sources)) == ["preprocess.build", "preprocess.outofcore",
                                             "preprocess.build"]
    assert _private_imports(*sources["preprocess.outofcore"][:1], "preprocess.outofcore") == [
        "preprocess.outofcore: from .build import _metadata"]
