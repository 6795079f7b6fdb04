"""Crafted `.lod` files whose checksums all match: a hostile or wrong writer can recompute a
CRC, so opening checks the metadata's schema and the page table, and reading a page checks
its indices. Each case is one line naming the file, never a traceback, a huge allocation or
a picture drawn from indices that point elsewhere. And a file changed while open: truncated
or rewritten in place, it is refused on the next read instead of killing the process
(SIGBUS through a mapping)."""

import json
import os
import subprocess
import sys
import time
import zlib

import numpy as np
import pytest

from molod_addon.core.dataset import Dataset
from preprocess.build import build_lod, build_lod_from_atoms
from preprocess.errors import InputError, LodFormatError
from preprocess.lodfile import INSTANCE_DTYPE, LodFile
from preprocess.structure import Atoms

from cli_run import run
from crafted import Crafted
from conftest import ROOT, data_file


@pytest.fixture(scope="module")
def small_lod(tmp_path_factory):
    """1f2n's deposited model (4,730 atoms) in pages of at most 1,000 atoms."""
    path = tmp_path_factory.mktemp("hostile") / "1f2n.lod"
    build_lod(data_file("1f2n.pdb"), path, max_atoms_per_page=1000)
    return path


@pytest.fixture
def crafted(small_lod, tmp_path):
    return Crafted(small_lod, tmp_path / "crafted.lod")


def _deeply_nested(crafted):
    return crafted.write(b"[" * 100_000 + b"]" * 100_000)


def _set(*keys, value):
    def change(crafted):
        target = crafted.metadata
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = value
        return crafted.write()
    return change


def _drop(key):
    def change(crafted):
        del crafted.metadata[key]
        return crafted.write()
    return change


def _extra_level(crafted):
    crafted.metadata["levels"].append(dict(crafted.metadata["levels"][-1], level=8))
    return crafted.write()


def _page_count(crafted):
    crafted.pages["count"][0, 0] = 2**32 - 1
    return crafted.write()


def _page_offset(crafted):
    crafted.pages["offset"][1, 0] += 1
    return crafted.write()


def _page_box(crafted):
    crafted.pages["box_min"][2, 0] = np.nan
    return crafted.write()


def _page_error(value):
    def craft(crafted):
        crafted.pages["error_max"][1, 2] = value
        return crafted.write()
    return craft


def _page_box_apart(crafted):
    # a page box beside what its levels' boxes say: culled where it should be drawn
    crafted.pages["box_min"][0] += 500.0
    crafted.pages["box_max"][0] += 500.0
    return crafted.write()


def _no_elements(crafted):
    crafted.metadata["element_symbols"] = []
    return crafted.write()


def _bounds_elsewhere(crafted):
    crafted.metadata["bounds"] = {"min": [1000.0, 1000.0, 1000.0],
                                  "max": [1100.0, 1100.0, 1100.0]}
    return crafted.write()


def _section_outside(crafted):
    crafted.metadata["sections"]["points_0"]["offset"] = crafted.meta_offset
    return crafted.write()


def _displacement(page, level, value):
    """A page's mean displacement changed, its CRC recomputed: what Auto counts, lying."""
    def craft(crafted):
        def change(rows):
            rows[page, level] = value(crafted) if callable(value) else value
        crafted.change_rows("displacement", np.dtype("<f4"), change)
        crafted.metadata["displacement"]["crc"] = zlib.crc32(
            crafted.rows("displacement", np.dtype("<f4")).tobytes())
        return crafted.write()
    return craft


@pytest.mark.parametrize("craft, problem", [
    (_deeply_nested, "corrupt metadata (nested too deeply)"),
    (lambda c: c.write(b"\xff\xfe not json"), "corrupt metadata (not JSON)"),
    (lambda c: c.write(b"[]"), "corrupt metadata (metadata is not an object)"),
    (_set("sections", value=[]), "corrupt metadata (metadata.sections is not an object)"),
    (_drop("source"), "corrupt metadata (metadata.source is missing)"),
    (_drop("parameters"), "corrupt metadata (metadata.parameters is missing)"),
    (_drop("element_symbols"), "corrupt metadata (metadata.element_symbols is missing)"),
    (_set("atoms", value=True), "corrupt metadata (metadata.atoms is not an integer)"),
    (_set("atoms", value=10**30), "corrupt metadata (metadata.atoms is out of range)"),
    (_set("levels", 1, "error_max", value=float("inf")),
     "corrupt metadata (metadata.levels[1].error_max is not finite)"),
    (_set("pages", value=2**32 - 1),
     "corrupt metadata (a level has fewer points than pages, or more than atoms)"),
    (_set("format", value="other"), "corrupt metadata (format is 'other', not 'molod-lod')"),
    (_extra_level, "corrupt metadata (section points_8 is missing)"),
    (_section_outside, "corrupt metadata (section points_0 lies outside the file's data)"),
    (_page_count, "corrupt page table (page counts do not add up to the levels' points)"),
    (_page_offset, "corrupt page table (page offsets do not follow the page counts)"),
    (_page_box, "corrupt page table (page boxes (box_min) are not finite or not ordered)"),
    # checksums that hold over content that lies (a blank, partial or mirrored picture)
    (_page_error(float("nan")),
     "corrupt page table (page errors (error_max) are not finite and non-negative)"),
    (_page_error(float("inf")),
     "corrupt page table (page errors (error_max) are not finite and non-negative)"),
    (_page_error(-1.0),
     "corrupt page table (page errors (error_max) are not finite and non-negative)"),
    (_page_box_apart, "corrupt page table (page boxes are not their levels' boxes together)"),
    (_set("bounds", "max", value=[1e300, 1e300, 1e300]),
     "corrupt metadata (bounds.max lies beyond ±1.1e+07 Å)"),
    (_set("bounds", "min", value=[1e5, 1e5, 1e5]),
     "corrupt metadata (bounds.min lies above bounds.max)"),
    (_bounds_elsewhere, "corrupt page table (bounds are not those of the pages' atoms)"),
    (_no_elements, "corrupt metadata (no element symbols or no chain names"),
    (_set("levels", 2, "error_mean", value=-0.5),
     "corrupt metadata (level 2: errors not 0 <= mean <= max)"),
    (_displacement(1, 2, float("nan")),
     "corrupt displacement (a mean displacement is negative or not finite)"),
    (_displacement(0, 0, 0.5), "corrupt displacement (a mean displacement at level 0 is not 0)"),
    # a level said to lie nearer its atoms than its mean error allows (Auto would draw it)
    (_displacement(2, 3, lambda c: 2 * float(c.pages["error_mean"][2, 3]) + 1),
     "corrupt displacement (a mean displacement is larger than its level's mean error)"),
    (lambda c: c.write() if c.metadata["displacement"].update(crc=1) is None else None,
     "corrupt displacement (checksum mismatch)"),
    (_set("visibility", "crc", value=1), "corrupt visibility (checksum mismatch)"),
    (_set("visibility", "cell_angstrom", value=0),
     "corrupt metadata (visibility: no directions, or a cell that is not positive)"),
])
def test_crafted_metadata_and_page_tables_are_refused_on_opening(crafted, craft, problem):
    path = craft(crafted)
    with pytest.raises(LodFormatError) as raised:
        LodFile(path)
    assert str(raised.value).startswith(f"{path}: {problem}")
    assert "\n" not in str(raised.value)


def _parent_out_of_range(crafted):
    def change(points):
        first = int(crafted.pages["offset"][0, 0])
        beyond = int(crafted.pages["count"][0, 1]) + 5
        points[first, 3] = (points[first, 3] & 0xFFFF) | (beyond << 16)
    crafted.change_rows("points_0", np.dtype("<u4"), change)
    crafted.recompute_page(0, 0)
    return crafted.write(), (0, 0)


def _atom_out_of_range(crafted):
    def change(atom):
        atom[int(crafted.pages["offset"][1, 1])] = int(crafted.pages["count"][1, 0])
    crafted.change_rows("atom_1", np.dtype("<u2"), change)
    crafted.recompute_page(1, 1)
    return crafted.write(), (1, 1)


def _position_not_finite(crafted):
    def change(points):
        points[int(crafted.pages["offset"][2, 2]), 0] = np.float32(np.nan).view(np.uint32)
    crafted.change_rows("points_2", np.dtype("<u4"), change)
    crafted.recompute_page(2, 2)
    return crafted.write(), (2, 2)


def _field_out_of_range(field, dtype, value):
    def craft(crafted):
        def change(rows):
            rows[int(crafted.pages["offset"][3, 0])] = value(crafted.metadata)
        crafted.change_rows(field, np.dtype(dtype), change)
        crafted.recompute_atoms(3)
        return crafted.write(), (3, None)
    return craft


@pytest.mark.parametrize("craft, problem", [
    (_parent_out_of_range, "page 0 is corrupt (level 0: parent id out of range)"),
    (_atom_out_of_range, "page 1 is corrupt (level 1: representative atom out of range)"),
    (_position_not_finite, "page 2 is corrupt (level 2: position not finite)"),
    (_field_out_of_range("element", "u1", lambda m: len(m["element_symbols"])),
     "page 3 is corrupt (element index out of range)"),
    (_field_out_of_range("chain", "<u4", lambda m: 2**32 - 1),
     "page 3 is corrupt (chain index out of range)"),
    # a page's visibility changed: the atom CRC leaves it out, its own CRC finds it
    (_field_out_of_range("visibility", "u1", lambda m: 7), "page 3 is corrupt (atom fields)"),
])
def test_crafted_pages_are_refused_when_read(crafted, craft, problem):
    path, (page, level) = craft(crafted)
    lod = LodFile(path)  # opening reads no page
    with pytest.raises(LodFormatError, match=f"^{path}: {problem}$".replace("(", r"\(")
                       .replace(")", r"\)")):
        lod.points(page, level) if level is not None else lod.atom_fields(page)
    assert lod.verify() == [f"{path}: {problem}"]
    # the renderer's reading path says the same
    dataset = Dataset(path)
    with pytest.raises(LodFormatError, match="is corrupt"):
        dataset.points(page, level) if level is not None else dataset.colours(page, 0, "CHAIN")


def _level_box_shrunk(crafted):
    # a level's box inside its points, its page's box made to agree: opening cannot tell
    # without reading every point, --verify does
    crafted.pages["level_box_max"][2, 1] -= 3.0
    crafted.pages["box_max"][2] = crafted.pages["level_box_max"][2].max(axis=0)
    return crafted.write()


def test_a_box_that_does_not_hold_its_points_is_found_by_verify(crafted):
    path = _level_box_shrunk(crafted)
    assert LodFile(path).pages is not None  # opens: O(pages) cannot see it
    problem = f"{path}: page 2 is corrupt (level 1: a sphere outside its box)"
    assert LodFile(path).verify() == [problem]
    result = run("info", path, "--verify")
    assert result.returncode == 1
    assert "verified: 1 corrupt page levels" in result.stdout
    assert f"molod: error: {problem}" in result.stderr


def test_verify_passes_an_honest_file(small_lod):
    result = run("info", small_lod, "--verify")
    assert result.returncode == 0, result.stderr
    assert "verified: every page intact (checksums, indices, spheres in their boxes)" in (
        result.stdout)


def test_a_mirroring_instance_is_refused_on_opening(tmp_path):
    source = tmp_path / "instanced.lod"
    build_lod(data_file("1f2n.cif"), source, assembly="1", jobs=1)
    crafted = Crafted(source, tmp_path / "mirrored.lod")

    def mirror(instances):  # copy 5 as in a mirror: a row of its rotation negated
        instances["transform"][5, 0] *= -1

    crafted.change_rows("instances", np.dtype(INSTANCE_DTYPE), mirror)
    crafted.recompute_instances()
    with pytest.raises(LodFormatError, match=r"a transform mirrors \(a rotation's "
                                             r"determinant is 1, not -1\)"):
        LodFile(crafted.write())


def test_info_is_one_line_for_a_crafted_file(crafted):
    path = _set("levels", 1, "error_max", value=float("inf"))(crafted)
    result = run("info", path, "--json")
    assert result.returncode == 2
    assert result.stdout == ""
    assert result.stderr.strip() == (f"molod: error: {path}: corrupt metadata "
                                     "(metadata.levels[1].error_max is not finite)")


def test_atoms_a_lod_cannot_hold_are_refused_before_building(tmp_path):
    """Atoms from a script at ±3e38 Å used to build a file with infinite errors."""
    position = np.array([[-3e38, 0, 0], [3e38, 0, 0], [0, 0, 0]], np.float32)
    atoms = Atoms(position, np.full(3, 1.7, np.float32), np.zeros(3, np.uint8),
                  np.zeros(3, np.uint32), np.arange(3, dtype=np.int32), ("C",), ("A",))
    with pytest.raises(InputError, match=r"^huge: 2 atom\(s\) not finite or beyond ±1e\+06 Å "
                                         r"\(first: atom 0\)$"):
        build_lod_from_atoms(atoms, tmp_path / "huge.lod", {"name": "huge"})
    assert list(tmp_path.iterdir()) == []


# --- a file changed while it is open ---

@pytest.fixture
def opened_copy(small_lod, tmp_path):
    path = tmp_path / "open.lod"
    path.write_bytes(small_lod.read_bytes())
    lod = LodFile(path)
    before = lod.points(0, 0).copy()
    time.sleep(0.02)  # past the file system's timestamp granularity
    return path, lod, before


def test_truncated_while_open_is_refused_not_a_bus_error(opened_copy):
    path, lod, _ = opened_copy
    os.truncate(path, path.stat().st_size // 3)
    last = len(lod) - 1
    with pytest.raises(LodFormatError, match=f"^{path}: changed on disk since it was opened; "
                                             "open it again$"):
        lod.points(last, 0)
    with pytest.raises(LodFormatError, match="changed on disk"):
        lod.points(0, 0)  # read before: not served again unchecked


def test_rewritten_in_place_while_open_is_refused(opened_copy):
    path, lod, _ = opened_copy
    with open(path, "r+b") as file:  # the same size, other bytes
        file.seek(-100, os.SEEK_END)
        file.write(bytes(50))
    with pytest.raises(LodFormatError, match="changed on disk since it was opened"):
        lod.points(0, 0)


def test_replaced_by_rename_keeps_reading_what_was_opened(opened_copy, tmp_path):
    path, lod, before = opened_copy
    rebuilt = tmp_path / "rebuilt.lod"
    build_lod(data_file("1f2n.pdb"), rebuilt)  # one page instead of eight
    os.replace(rebuilt, path)  # as a build writes its output
    assert np.array_equal(lod.points(0, 0), before)
    assert len(Dataset(path).counts) != len(lod)  # opened again, it is the new file


def test_dataset_truncated_while_open_reports_one_line(small_lod, tmp_path):
    """What the renderer reads through, in a process of its own: a SIGBUS would end it with
    status 135 (-7) instead of the one line."""
    path = tmp_path / "open.lod"
    path.write_bytes(small_lod.read_bytes())
    script = (
        "import os, sys; from molod_addon.core.dataset import Dataset\n"
        "from preprocess.errors import LodFormatError\n"
        f"d = Dataset({str(path)!r}); d.colours(0, 0, 'ELEMENT')\n"
        f"os.truncate({str(path)!r}, 200)\n"
        "try:\n    d.points(d.n_pages - 1, 0)\n"
        "except LodFormatError as error:\n    print(error); sys.exit(2)\n")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert result.returncode == 2, result.stderr
    assert result.stdout.strip() == f"{path}: changed on disk since it was opened; open it again"
