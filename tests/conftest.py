"""Shared fixtures. Real structures come from ../shared/data beside the project; when they are
missing the tests that need them fail (never skip), so CI cannot pass without them."""

from pathlib import Path

import pytest

from preprocess.build import build_lod

#: The project's root folder.
ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"


def data_file(name):
    """Path of a file in ../shared/data; raises when it is missing."""
    path = DATA / name
    if not path.is_file():
        raise FileNotFoundError(
            f"{path} is missing: the tests need the real structures of ../shared/data")
    return path


#: The row of 1f2n.cif's ``pdbx_struct_assembly_gen`` that builds assembly 1 (tests rewrite it).
ASSEMBLY_ROW_1F2N = "1 '(1-60)'           A,B,C,D,E,F,G,H,I \n"


#: The marker of each folder's tests (pytest.ini describes them).
LAYERS = ("preprocess", "core", "render", "blender")


def pytest_collection_modifyitems(items):
    """Mark each test with its layer, the folder it is in, so that ``-m core`` or
    ``-m "not slow"`` picks tests by layer and speed."""
    for item in items:
        folder = Path(item.fspath).parent.name
        if folder in LAYERS:
            item.add_marker(folder)


VIRION = "petworld-sarscov2.bcif"
#: Each ingredient of the virion: name, model, atoms of one copy, copies (the data manifest,
#: counted by two readers; pdbx_model.instances gives the same copies).
INGREDIENTS = [("E", 1, 16_875, 50), ("M", 2, 17_942, 100), ("M2", 3, 18_074, 100),
               ("S", 4, 85_354, 30), ("membrane_rho", 5, 14_537, 340),
               ("membrane_tri", 6, 7_031, 40), ("Nest", 7, 36_380, 28),
               ("Pyramid", 8, 36_380, 8)]
VIRION_ATOMS = 13_539_470


@pytest.fixture(scope="session")
def lod_virion(tmp_path_factory):
    """PetWorld's virion, assembly 1, instanced (8 ingredients, 696 copies), built once."""
    path = tmp_path_factory.mktemp("lod") / "virion.lod"
    build_lod(data_file(VIRION), path, assembly="1", jobs=2)
    return path


@pytest.fixture(scope="session")
def lod_1f2n(tmp_path_factory):
    """1f2n assembly 1 (283,800 atoms: 60 instances of its 4,730) built once, with --jobs 2."""
    path = tmp_path_factory.mktemp("lod") / "1f2n-assembly1.lod"
    build_lod(data_file("1f2n.cif"), path, assembly="1", jobs=2)
    return path


@pytest.fixture(scope="session")
def lod_1f2n_flat(tmp_path_factory):
    """1f2n assembly 1 flattened (283,800 atoms stored, in 64 pages), built once."""
    path = tmp_path_factory.mktemp("lod") / "1f2n-assembly1-flat.lod"
    build_lod(data_file("1f2n.cif"), path, assembly="1", jobs=2, flatten=True)
    return path


@pytest.fixture(scope="session", autouse=True)
def release_gpu_resources():
    """Free what the render tests left on the GPU, so that Blender's exit-time leak check
    stays quiet (and would show a real leak)."""
    yield
    import sys

    if "molod_addon.blender.scene" in sys.modules:
        sys.modules["molod_addon.blender.scene"].release()


@pytest.fixture
def preferences(tmp_path):
    """molod enabled as an add-on (so it has preferences) in a scene saved as
    tmp/scene.blend (bpy-wheel tests); disabled again afterwards."""
    import bpy  # first: it puts Blender's modules (addon_utils) on the path
    import addon_utils

    from blender_scene import Scene

    Scene()
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    addon_utils.enable("molod_addon", default_set=True)
    yield bpy.context.preferences.addons["molod_addon"].preferences
    addon_utils.disable("molod_addon", default_set=True)
