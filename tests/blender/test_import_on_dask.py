"""The import operator with the add-on's Dask scheduler preference, in the bpy wheel (real
Blender, background mode): molod enabled as an add-on, its preference set as a user sets it,
and real structures imported through ``build --scheduler``."""

import json
import subprocess
import sys
import textwrap

import pytest

from conftest import ROOT, data_file
from without_dask import site_without_dask


def _import(**options):
    import bpy

    return bpy.ops.molod.import_structure(filepath=str(data_file("9bhh.bcif.gz")),
                                          max_atoms_per_page=8192, cache_location="BLEND",
                                          **options)


def test_with_the_preference_local_an_import_builds_on_a_local_cluster(preferences, tmp_path,
                                                                       capfd):
    import bpy

    preferences.dask_scheduler = "local"
    capfd.readouterr()
    assert _import() == {"FINISHED"}
    assert "built on Dask local" in capfd.readouterr().out
    holder = bpy.data.objects["9bhh"]
    cached = list((tmp_path / "molod_cache").iterdir())
    assert len(cached) == 1 and cached[0].suffix == ".lod"  # and no temporary folder
    assert holder.molod.lod_path == "//molod_cache/" + cached[0].name
    from molod_addon.blender.scene import open_dataset

    dataset = open_dataset(cached[0])
    assert dataset.points_total == 92_756 and dataset.n_pages > 1


@pytest.mark.parametrize("setting, message", [
    ("tcp://scheduler", "Dask scheduler (Preferences > Add-ons > molod): 'tcp://scheduler' "
                        "is neither 'local' nor a dask scheduler address tcp://HOST:PORT"),
    ("tcp://127.0.0.1:1", "cannot reach the dask scheduler at tcp://127.0.0.1:1 within 5 s"),
])
def test_a_scheduler_preference_that_cannot_work_fails_the_import_in_one_line(
        preferences, tmp_path, setting, message):
    import bpy

    preferences.dask_scheduler = setting
    with pytest.raises(RuntimeError) as raised:
        _import()
    assert message in str(raised.value) and "Traceback" not in str(raised.value)
    assert len(str(raised.value).strip().splitlines()) == 1
    cache = tmp_path / "molod_cache"
    assert not cache.exists() or list(cache.iterdir()) == []
    assert [o.name for o in bpy.data.objects] == ["camera"]


# A Blender whose Python has no dask, as one without molod's bundled wheels: bpy in a Python
# started with -S on this site-packages less dask and distributed. Prints one JSON line.
NO_DASK_SCRIPT = textwrap.dedent(r'''
    import json, os, sys

    root, structure, blend = sys.argv[1:4]
    import bpy  # first: it puts Blender's modules (addon_utils) on the path
    import addon_utils

    import importlib.util

    out = {"dask_importable": any(importlib.util.find_spec(m) is not None
                                  for m in ("dask", "distributed"))}
    sys.path.insert(0, os.path.join(root, "tests"))
    from blender_scene import Scene

    Scene()
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    addon_utils.enable("molod_addon", default_set=True)
    preferences = bpy.context.preferences.addons["molod_addon"].preferences
    preferences.dask_scheduler = "local"
    try:
        out["with_dask"] = sorted(bpy.ops.molod.import_structure(
            filepath=structure, cache_location="BLEND"))
    except RuntimeError as error:
        out["with_dask"] = str(error)
    cache = os.path.join(os.path.dirname(blend), "molod_cache")
    out["cache_after_failure"] = sorted(os.listdir(cache)) if os.path.isdir(cache) else []
    out["objects_after_failure"] = [o.name for o in bpy.data.objects]
    preferences.dask_scheduler = ""
    out["without_dask"] = sorted(bpy.ops.molod.import_structure(
        filepath=structure, cache_location="BLEND"))
    out["objects"] = [o.name for o in bpy.data.objects]
    print("RESULT " + json.dumps(out))
''')


def test_without_dask_in_blenders_python_the_import_names_the_preference_and_blender_goes_on(
        tmp_path):
    packages = site_without_dask(tmp_path)
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path),
           "PYTHONPATH": f"{ROOT}:{packages}"}
    proc = subprocess.run(
        [sys.executable, "-S", "-c", NO_DASK_SCRIPT, str(ROOT), str(data_file("1f2n.cif")),
         str(tmp_path / "scene.blend")], cwd=tmp_path, env=env, capture_output=True, text=True,
        timeout=300)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, f"bpy subprocess failed:\n{proc.stdout}\n{proc.stderr}"
    out = json.loads(lines[-1].removeprefix("RESULT "))

    assert out["dask_importable"] is False
    assert out["with_dask"] == (
        "Error: Dask scheduler (Preferences > Add-ons > molod) is set, but this Python cannot "
        "import dask and distributed: install molod's extension zip for this platform (it "
        "bundles them) or pip install dask distributed into this Python, or empty the setting "
        "to build without Dask\n")
    assert out["cache_after_failure"] == [] and out["objects_after_failure"] == ["camera"]
    assert out["without_dask"] == ["FINISHED"] and sorted(out["objects"]) == ["1f2n", "camera"]
