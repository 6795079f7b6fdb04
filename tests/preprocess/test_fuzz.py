"""Seeded random damage to small real files: byte flips and truncations of a `.lod` and of
PDB, mmCIF and BinaryCIF files of 1f2n. Every case must end in a clean error (the project's
error, one line that names the file) or a result: for a `.lod`, whose every byte that
matters is under a checksum, a result equal to the intact file's; for a structure file,
where a flipped digit is still a structure, atoms that a `.lod` can hold. Never another
exception, and never a hang (each case has a deadline)."""

import signal
from contextlib import contextmanager

import numpy as np
import pytest

from molod_addon.core.dataset import Dataset
from preprocess.build import build_lod
from preprocess.errors import InputError
from preprocess.formats import MAX_COORDINATE
from preprocess.structure import read_structure

from conftest import data_file

CASES = 200  # per file
DEADLINE_S = 10  # per case: a hang, not a speed test (a clean case takes ~0.03 s)


@contextmanager
def deadline(seconds, case):
    def expire(signum, frame):
        raise AssertionError(f"{case}: no answer within {seconds} s")
    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def damaged(clean, rng):
    """`clean` with 1-4 bytes flipped (three cases in four) or cut short (one in four), and
    what was done, for the failure message."""
    data = bytearray(clean)
    if rng.random() < 0.25:
        cut = int(rng.integers(0, len(data)))
        return bytes(data[:cut]), f"truncated to {cut} bytes"
    offsets = rng.integers(0, len(data), int(rng.integers(1, 5)))
    for offset in offsets:
        data[offset] ^= int(rng.integers(1, 256))
    return bytes(data), f"bytes flipped at {sorted(offsets.tolist())}"


def outcomes(path, clean, read, seed):
    """Read `CASES` damaged copies of `clean` written at `path`; return the outcome of each:
    "error" or the result of `read`. Any other exception fails, naming the case."""
    rng = np.random.default_rng(seed)
    results = []
    for case in range(CASES):
        data, how = damaged(clean, rng)
        path.write_bytes(data)
        label = f"{path.name} case {case} ({how})"
        with deadline(DEADLINE_S, label):
            try:
                results.append(read(path))
            except InputError as error:
                message = str(error)
                assert message.startswith(f"{path}: ") and "\n" not in message, (label, message)
                results.append("error")
    return results


# --- .lod ---

def lod_contents(path):
    """Everything the renderer reads of a .lod: every page's points and colours at every
    level, its boxes and errors."""
    dataset = Dataset(path)
    contents = [dataset.box_min, dataset.box_max, dataset.level_box_min, dataset.counts,
                dataset.error]
    for page in range(dataset.n_pages):
        for level in range(dataset.n_levels):
            contents += [dataset.points(page, level),
                         dataset.colours(page, level, "ELEMENT"),
                         dataset.colours(page, level, "CHAIN")]
    return contents


@pytest.mark.slow
def test_damaged_lod_files_are_refused_or_read_as_intact(tmp_path):
    intact = tmp_path / "intact.lod"
    build_lod(data_file("1f2n.pdb"), intact, max_atoms_per_page=2000)
    expected = lod_contents(intact)
    results = outcomes(tmp_path / "damaged.lod", intact.read_bytes(), lod_contents, seed=15)
    for case, result in enumerate(results):
        if result != "error":
            assert all(np.array_equal(a, b) for a, b in zip(result, expected)), case
    # most damage is caught (flips in alignment padding are harmless)
    assert results.count("error") > 0.9 * CASES


# --- structure files ---

def _small_pdb(path):
    """1f2n.pdb's header (with REMARK 350, applied to chain A alone: a listed chain without
    atoms is refused) and its first 300 atoms, all of chain A."""
    text = data_file("1f2n.pdb").read_text()
    assert "APPLY THE FOLLOWING TO CHAINS: A, B, C      " in text
    lines = text.replace("APPLY THE FOLLOWING TO CHAINS: A, B, C      ",
                         "APPLY THE FOLLOWING TO CHAINS: A            ").splitlines(keepends=True)
    header = [line for line in lines if not line.startswith(("ATOM", "HETATM", "TER",
                                                              "ANISOU", "CONECT", "MASTER",
                                                              "END"))]
    atoms = [line for line in lines if line.startswith("ATOM")][:300]
    path.write_text("".join(header + atoms) + "END\n")
    return path


def _small_pdbx(path, kind):
    """1f2n's first 300 atoms (all of chain A) and its assembly categories, assembly 1
    applied to chain A alone (a listed chain without atoms is refused), as mmCIF or
    BinaryCIF."""
    import biotite.structure.io.pdbx as pdbx

    file_class = pdbx.CIFFile if kind == "cif" else pdbx.BinaryCIFFile
    source = file_class.read(data_file(f"1f2n.{kind}"))
    small = file_class()
    pdbx.set_structure(small, pdbx.get_structure(source, model=1)[:300])
    for name in ("pdbx_struct_assembly", "pdbx_struct_oper_list"):
        small.block[name] = source.block[name]
    gen = source.block["pdbx_struct_assembly_gen"]
    small.block["pdbx_struct_assembly_gen"] = type(gen)({
        "assembly_id": gen["assembly_id"].as_array(str)[:1],
        "oper_expression": gen["oper_expression"].as_array(str)[:1],
        "asym_id_list": ["A"]})
    small.write(path)
    return path


def structure_of(path):
    atoms = read_structure(path, "1")
    # what a .lod can hold; the build refuses anything else in one line
    assert len(atoms) > 0
    assert (np.abs(atoms.position) <= MAX_COORDINATE).all()
    assert np.isfinite(atoms.radius).all() and (atoms.radius > 0).all()
    assert atoms.element.max() < len(atoms.element_symbols)
    assert atoms.chain.max() < len(atoms.chain_names)
    return atoms


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["pdb", "cif", "bcif"])
def test_damaged_structure_files_are_refused_or_read(tmp_path, kind):
    intact = (_small_pdb(tmp_path / "small.pdb") if kind == "pdb"
              else _small_pdbx(tmp_path / f"small.{kind}", kind))
    assert len(structure_of(intact)) == 300 * 60  # the 60 copies of assembly 1
    results = outcomes(tmp_path / f"damaged.{kind}", intact.read_bytes(), structure_of,
                       seed=15)
    assert results.count("error") >= 0.1 * CASES  # the damage is noticed, not swallowed
