"""The extension bundles Dask: the linux-x64 wheels that `tools/build_extension.py` resolves
for Python 3.11 (the zip's, from the same build/wheels cache; the first run downloads them)
run ``build --scheduler local`` on their own, beside numpy alone, as Blender's Python does
with the installed extension, and build the file local processes build."""

import importlib.util
import os
import subprocess
import sys
import zipfile

import numpy
import pytest

from conftest import ROOT, data_file

SCRIPT = ROOT / "tools" / "build_extension.py"


@pytest.fixture(scope="module")
def bundled_site(tmp_path_factory):
    """The linux-x64 cp311 wheels of the extension unpacked into one folder, and a folder
    with nothing but this Python's numpy (Blender's own)."""
    spec = importlib.util.spec_from_file_location("build_extension_for_dask", SCRIPT)
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    wheels = tool.resolve_wheels(ROOT / "build" / "wheels", "linux-x64", "3.11",
                                 tool.read_pins(ROOT / "requirements.txt"))
    names = {wheel.name.split("-")[0].lower() for wheel in wheels}
    assert {"dask", "distributed", "tornado", "msgpack", "cloudpickle", "psutil"} <= names
    assert "numpy" not in names
    folder = tmp_path_factory.mktemp("bundled")
    site, numpy_only = folder / "site-packages", folder / "numpy-only"
    numpy_only.mkdir()
    for wheel in wheels:
        with zipfile.ZipFile(wheel) as archive:
            archive.extractall(site)
    packages = os.path.dirname(os.path.dirname(numpy.__file__))
    for entry in os.listdir(packages):
        if entry == "numpy" or entry.startswith(("numpy-", "numpy.libs")):
            (numpy_only / entry).symlink_to(os.path.join(packages, entry))
    return site, numpy_only


def _isolated(site, numpy_only, *arguments):
    """This Python with -S on the project, the unpacked wheels and numpy only."""
    env = {"PATH": "/usr/bin:/bin", "HOME": str(site.parent),
           "PYTHONPATH": os.pathsep.join([str(ROOT), str(site), str(numpy_only)])}
    return subprocess.run([sys.executable, "-S", *map(str, arguments)], cwd=site.parent,
                          env=env, capture_output=True, text=True, timeout=300)


def test_the_bundled_wheels_alone_build_on_a_local_cluster(bundled_site, tmp_path):
    site, numpy_only = bundled_site
    where = _isolated(site, numpy_only, "-c",
                      "import dask, distributed, tornado; "
                      "print(dask.__file__, distributed.__file__, tornado.__file__)")
    assert where.returncode == 0, where.stderr
    assert all(path.startswith(str(site)) for path in where.stdout.split()), where.stdout

    built = {}
    for name, extra in (("local", []), ("dask", ["--scheduler", "local"])):
        built[name] = tmp_path / f"{name}.lod"
        proc = _isolated(site, numpy_only, "-m", "preprocess", "build",
                         data_file("9bhh.bcif.gz"), "-o", built[name], "--jobs", "2",
                         "--max-atoms-per-page", "8192", *extra)
        assert proc.returncode == 0, proc.stderr
        assert "clustering pages: " in proc.stderr
    assert built["dask"].read_bytes() == built["local"].read_bytes()
