"""The installable extension: `tools/build_extension.py` builds the linux-x64 zip with Blender's own
extension tool, Blender's validator accepts it, and the real bpy module installs, enables and
disables it.

Installing happens in a subprocess with its own Blender user directory
(BLENDER_USER_RESOURCES), never in this pytest process, which has molod registered from the
checkout already. The first run downloads the linux wheels into build/wheels (about 190 MB from
PyPI); later runs are offline.
"""

import importlib.util
import json
import os
import subprocess
import sys
import textwrap
import tomllib
import zipfile
from pathlib import Path

import pytest

from conftest import ROOT

SCRIPT = ROOT / "tools" / "build_extension.py"
ZIP = ROOT / "build" / "extension" / "molod-0.1.0-linux_x64.zip"
EXTENSION = "bl_ext.user_default.molod"


def _load_build_script():
    spec = importlib.util.spec_from_file_location("build_extension", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def linux_zip():
    """Build only the linux-x64 zip (the wheel cache under build/wheels makes re-runs offline)."""
    proc = subprocess.run([sys.executable, str(SCRIPT), "--platform", "linux-x64"],
                          cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, f"build_extension.py failed:\n{proc.stdout}\n{proc.stderr}"
    assert "molod-0.1.0-linux_x64.zip" in proc.stdout
    assert ZIP.is_file()
    return ZIP


def test_committed_manifest_is_valid_on_its_own():
    """A checkout is an extension too (without bundled wheels): its manifest must validate."""
    blender_ext, tags = _load_build_script().blender_tools()
    proc = subprocess.run([sys.executable, str(blender_ext), "validate", "--valid-tags", str(tags),
                           str(ROOT)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    assert "wheels" not in manifest and "platforms" not in manifest


def test_zip_passes_blenders_validator(linux_zip):
    blender_ext, tags = _load_build_script().blender_tools()
    proc = subprocess.run([sys.executable, str(blender_ext), "validate", "--valid-tags", str(tags),
                           str(linux_zip)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Success" in proc.stdout


def test_zip_holds_the_extension_and_its_wheels_only(linux_zip):
    with zipfile.ZipFile(linux_zip) as zf:
        names = zf.namelist()
        manifest = tomllib.loads(zf.read("blender_manifest.toml").decode())

    assert {"blender_manifest.toml", "__init__.py", "molod_addon/__init__.py",
            "molod_addon/blender/engine.py", "molod_addon/core/frame.py",
            "molod_addon/render/passes/impostor.py", "preprocess/__init__.py",
            "preprocess/lodfile.py"} <= set(names)
    shaders = {f"shaders/{p.relative_to(ROOT / 'shaders').as_posix()}"
               for p in (ROOT / "shaders").rglob("*.glsl")}
    assert "shaders/lib/points.glsl" in shaders
    assert shaders and shaders <= set(names)

    top = {name.split("/")[0] for name in names}
    assert top == {"blender_manifest.toml", "__init__.py", "molod_addon", "preprocess", "shaders",
                   "wheels"}
    for name in names:
        assert "__pycache__" not in name and not name.endswith((".pyc", ".lod")), name
        assert not name.startswith(("tests/", ".venv/", "bench/", "build/", ".git")), name

    wheels = [name.removeprefix("wheels/") for name in names if name.startswith("wheels/")]
    for dist in ("fastcluster", "biotite", "biotraj", "scipy", "msgpack", "charset_normalizer"):
        for python in ("cp311", "cp313"):
            found = [w for w in wheels if w.startswith(f"{dist}-") and f"-{python}-" in w]
            assert len(found) == 1, (dist, python, wheels)
            assert "x86_64" in found[0] and "linux" in found[0], found
    for dist in ("networkx", "requests", "packaging", "certifi", "idna", "urllib3"):
        found = [w for w in wheels if w.startswith(f"{dist}-")]
        assert len(found) == 1 and found[0].endswith("-py3-none-any.whl"), (dist, wheels)
    assert not [w for w in wheels if w.startswith("numpy-")], "Blender ships numpy"
    assert not [w for w in wheels if "macosx" in w or "win_amd64" in w], wheels

    assert manifest["id"] == "molod"
    assert manifest["blender_version_min"] == "4.2.0"
    assert manifest["license"] == ["SPDX:GPL-3.0-or-later"]
    assert set(manifest["permissions"]) == {"files", "network"}
    assert manifest["build"]["generated"]["platforms"] == ["linux-x64"]
    assert sorted(w.removeprefix("./wheels/") for w in manifest["build"]["generated"]["wheels"]) \
        == sorted(wheels)


# Runs in a fresh Python with bpy and an empty Blender user directory; prints one JSON line.
INSTALL_SCRIPT = textwrap.dedent(r'''
    import json, os, subprocess, sys

    zip_path, numpy_only = sys.argv[1], sys.argv[2]
    user = os.environ["BLENDER_USER_RESOURCES"]
    site = os.path.join(user, "extensions", ".local", "lib",
                        "python{}.{}".format(*sys.version_info[:2]), "site-packages")
    # Blender puts the extensions' site-packages before the other site-packages when it exists
    # at start-up; do the same here, so that molod's imports come from the installed wheels and
    # not from the .venv this Python runs in.
    os.makedirs(site, exist_ok=True)
    sys.path.insert(0, site)

    import bpy  # noqa: E402  (first: it sets up Blender's module paths)
    import addon_utils  # noqa: E402

    out = {"site": site, "errors": []}
    out["preloaded"] = [m for m in ("biotite", "fastcluster") if m in sys.modules]
    prefs = bpy.context.preferences
    out["repos"] = [r.module for r in prefs.extensions.repos]
    out["install"] = sorted(bpy.ops.extensions.package_install_files(
        filepath=zip_path, repo="user_default", enable_on_install=True))

    name = "''' + EXTENSION + r'''"
    scene = bpy.context.scene

    def engines():
        """The bl_idname of every registered render engine class."""
        return sorted(c.bl_idname for c in bpy.types.RenderEngine.__subclasses__()
                      if c.is_registered and "bl_idname" in c.__dict__)

    out["enabled"] = name in prefs.addons
    out["loaded"] = list(addon_utils.check(name))
    module = sys.modules.get(name)
    out["module_file"] = getattr(module, "__file__", None)
    out["engines"] = engines()
    try:
        scene.render.engine = "MOLOD"
        out["engine_set"] = scene.render.engine
    except TypeError as error:
        out["engine_set"] = str(error)
    out["object_molod"] = hasattr(bpy.types.Object, "molod")

    import biotite
    import biotite.structure.io.pdbx
    import fastcluster
    import numpy as np
    out["biotite"] = [biotite.__version__, biotite.__file__]
    out["fastcluster"] = [fastcluster.__version__, fastcluster.__file__]
    out["centroid_rows"] = len(fastcluster.linkage(
        np.random.default_rng(1).random((50, 3)), method="centroid"))
    out["site_listing"] = sorted(os.listdir(site))

    # The wheels alone, beside Blender's numpy only: every module of the closure imports.
    probe = ("import sys, json; sys.path[:0] = sys.argv[1:3]; "
             "mods = ['biotite', 'biotite.structure.io.pdbx', 'biotite.database.rcsb', "
             "'biotraj', 'fastcluster', 'scipy', 'scipy.spatial', 'networkx', 'requests', "
             "'msgpack', 'packaging', 'certifi', "
             "'charset_normalizer', 'idna', 'urllib3']; "
             "import importlib; files = {m: importlib.import_module(m).__file__ for m in mods}; "
             "print(json.dumps(files))")
    proc = subprocess.run([sys.executable, "-S", "-c", probe, site, numpy_only],
                          capture_output=True, text=True)
    out["isolated"] = json.loads(proc.stdout) if proc.returncode == 0 else proc.stderr[-2000:]

    # Disabled while the scene still uses MOLOD, as a user would.
    addon_utils.disable(name, default_set=True,
                        handle_error=lambda ex: out["errors"].append(repr(ex)))
    out["enabled_after"] = name in prefs.addons
    out["engine_after"] = scene.render.engine
    out["engines_after"] = engines()
    out["object_molod_after"] = hasattr(bpy.types.Object, "molod")
    out["scene_molod_after"] = hasattr(bpy.types.Scene, "molod")
    out["site_after"] = sorted(os.listdir(site)) if os.path.isdir(site) else []
    print("RESULT " + json.dumps(out))
''')


def test_installs_enables_and_disables_in_blender(linux_zip, tmp_path):
    user = tmp_path / "blender-user"
    user.mkdir()
    # Blender's numpy stand-in: a folder holding nothing but the .venv's numpy.
    numpy_only = tmp_path / "numpy-only"
    numpy_only.mkdir()
    import numpy

    site_packages = Path(numpy.__file__).resolve().parent.parent
    for entry in site_packages.iterdir():
        if entry.name == "numpy" or entry.name.startswith(("numpy-", "numpy.libs")):
            (numpy_only / entry.name).symlink_to(entry)

    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    env.pop("PYTHONPATH", None)
    proc = subprocess.run([sys.executable, "-c", INSTALL_SCRIPT, str(linux_zip), str(numpy_only)],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, \
        f"install subprocess failed:\n{proc.stdout}\n{proc.stderr}"
    out = json.loads(lines[-1].removeprefix("RESULT "))
    site = out["site"]

    assert "user_default" in out["repos"]
    assert out["install"] == ["FINISHED"], out
    assert out["preloaded"] == []
    assert out["enabled"], proc.stdout + proc.stderr
    assert out["loaded"] == [True, True]
    assert out["module_file"] == str(user / "extensions" / "user_default" / "molod" / "__init__.py")
    assert "MOLOD" in out["engines"]
    assert out["engine_set"] == "MOLOD"
    assert out["object_molod"]

    assert out["biotite"][0] == "1.6.0" and out["biotite"][1].startswith(site), out["biotite"]
    assert out["fastcluster"][0] == "1.2.6", out["fastcluster"]
    assert out["fastcluster"][1].startswith(site), out["fastcluster"]
    assert out["centroid_rows"] == 49
    assert {"biotite", "fastcluster.py", "scipy", "networkx"} <= set(out["site_listing"])
    assert isinstance(out["isolated"], dict), \
        f"the wheels do not import beside numpy alone:\n{out['isolated']}"
    for module, path in out["isolated"].items():
        assert path.startswith(site), (module, path)

    assert out["errors"] == []
    assert not out["enabled_after"]
    assert "MOLOD" not in out["engines_after"]
    assert out["engine_after"] != "MOLOD"
    assert not out["object_molod_after"] and not out["scene_molod_after"]
    # Blender removes the wheels of an extension that is no longer enabled.
    assert "biotite" not in out["site_after"] and "fastcluster.py" not in out["site_after"]
