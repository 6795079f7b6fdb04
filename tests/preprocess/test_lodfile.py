import struct

import numpy as np
import pytest

from preprocess.build import build_lod, build_lod_from_atoms
from preprocess.errors import LodFormatError
from preprocess.lodfile import LodFile
from preprocess.pointcode import unpack_points
from preprocess.structure import read_structure

from conftest import data_file


@pytest.mark.slow
def test_round_trip_keeps_every_atom(lod_1f2n_flat):
    atoms = read_structure(data_file("1f2n.cif"), "1")
    lod = LodFile(lod_1f2n_flat)
    assert lod.metadata["atoms"] == len(atoms) == 283_800
    assert lod.metadata["levels"][0]["points"] == len(atoms)
    positions, radii, chains = [], [], []
    for page in range(len(lod)):
        position, radius, _, _ = unpack_points(lod.points(page, 0))
        positions.append(position)
        radii.append(radius)
        chains.append(lod.atom_fields(page)["chain"])
    position = np.concatenate(positions)
    # the same atoms, reordered by page: compare as sorted sets, bit for bit
    rows = lambda p: p[np.lexsort(p.T[::-1])]
    assert np.array_equal(rows(position), rows(atoms.position))
    assert np.abs(np.sort(np.concatenate(radii)) - np.sort(atoms.radius)).max() < 0.01
    assert len(np.unique(np.concatenate(chains))) == len(lod.metadata["chain_names"]) == 180


def test_page_table_counts_and_bounds(lod_1f2n):
    lod = LodFile(lod_1f2n)
    counts = lod.pages["count"].astype(np.int64)
    assert counts[:, 0].max() <= 32768
    assert np.all(counts[:, -1] == 1)
    assert [level["points"] for level in lod.metadata["levels"]] == counts.sum(axis=0).tolist()
    for page in range(len(lod)):
        for level in range(lod.n_levels):
            position, radius, parent, _ = unpack_points(lod.points(page, level))
            low = (position.astype(float) - radius[:, None]).min(axis=0)
            high = (position.astype(float) + radius[:, None]).max(axis=0)
            assert np.all(low >= lod.pages["level_box_min"][page, level])
            assert np.all(high <= lod.pages["level_box_max"][page, level])
            assert np.all(lod.pages["level_box_min"][page, level] >= lod.pages["box_min"][page])
            assert np.all(lod.pages["level_box_max"][page, level] <= lod.pages["box_max"][page])
            if level + 1 < lod.n_levels:
                assert parent.max() < counts[page, level + 1]


@pytest.mark.slow
def test_output_does_not_depend_on_jobs(tmp_path):
    atoms = read_structure(data_file("1f2n.pdb"))
    source = {"name": "1f2n.pdb"}
    build_lod_from_atoms(atoms, tmp_path / "one.lod", source, max_atoms_per_page=600, jobs=1)
    build_lod_from_atoms(atoms, tmp_path / "two.lod", source, max_atoms_per_page=600, jobs=2)
    assert (tmp_path / "one.lod").read_bytes() == (tmp_path / "two.lod").read_bytes()


def test_metadata_records_source_and_parameters(lod_1f2n):
    meta = LodFile(lod_1f2n).metadata
    assert meta["source"]["name"] == "1f2n.cif"
    assert len(meta["source"]["sha256"]) == 64
    assert meta["assembly"] == "1"
    assert meta["parameters"]["method"] == "centroid"
    assert meta["parameters"]["cutoffs"] == [2.0, 4.0, 8.0, 16.0, 32.0, 64.0]


def test_interrupted_build_leaves_nothing(tmp_path):
    def interrupt(stage, done, total):
        if stage == "clustering pages" and done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        build_lod(data_file("1f2n.cif"), tmp_path / "out.lod", max_atoms_per_page=1000,
                  jobs=1, progress=interrupt)
    assert list(tmp_path.iterdir()) == []


# --- damaged files: one-line errors that name the file ---

@pytest.fixture
def copy(lod_1f2n_flat, tmp_path):
    path = tmp_path / "copy.lod"
    path.write_bytes(lod_1f2n_flat.read_bytes())
    return path


def _patch(path, offset, data):
    with open(path, "r+b") as file:
        file.seek(offset)
        file.write(data)


def test_wrong_magic(copy):
    _patch(copy, 0, b"NOTALOD!")
    with pytest.raises(LodFormatError, match=f"^{copy}: not a .lod file"):
        LodFile(copy)


def test_wrong_version(copy):
    _patch(copy, 8, struct.pack("<I", 99))
    with pytest.raises(LodFormatError, match=f"^{copy}: .lod version 99 is not supported"):
        LodFile(copy)


def test_truncated(copy):
    size = copy.stat().st_size
    with open(copy, "r+b") as file:
        file.truncate(size // 2)
    with pytest.raises(LodFormatError, match=rf"^{copy}: truncated \({size // 2} of {size} bytes\)"):
        LodFile(copy)


def test_corrupt_page_is_found_and_refused(copy):
    lod = LodFile(copy)
    offset = lod.metadata["sections"]["points_1"]["offset"] + 16 * int(lod.pages["offset"][3, 1])
    del lod
    _patch(copy, offset + 5, b"\xff\xee")
    lod = LodFile(copy)  # opening reads no page
    assert lod.verify() == [f"{copy}: page 3 is corrupt (level 1)"]
    lod.points(3, 0)  # other levels of the page are intact
    with pytest.raises(LodFormatError, match="page 3 is corrupt"):
        lod.points(3, 1)


def test_corrupt_metadata(copy):
    size = copy.stat().st_size
    _patch(copy, size - 10, b"#")
    with pytest.raises(LodFormatError, match="corrupt metadata"):
        LodFile(copy)


def test_missing_and_tiny_files(tmp_path):
    with pytest.raises(LodFormatError, match="no such file"):
        LodFile(tmp_path / "absent.lod")
    (tmp_path / "tiny.lod").write_bytes(b"MOLOD")
    with pytest.raises(LodFormatError, match="not a .lod file"):
        LodFile(tmp_path / "tiny.lod")
