"""Seeded random damage to small real files: byte flips and truncations of a `.lod` and of
PDB, mmCIF and BinaryCIF files of 1f2n, and `.lod` files that lie with valid checksums (a
number of the page table, the metadata, a point or an instance changed and every checksum
recomputed, so that what a reader checks beyond them is exercised). Every case must end in
a clean error (the project's error, one line that names the file) or a result: for a
`.lod` whose bytes were flipped, a result equal to the intact file's (every byte that
matters is under a checksum); for one that lies, every page read whole with finite points;
for a structure file, where a flipped digit is still a structure, atoms that a `.lod` can
hold. Never another exception, and never a hang (each case has a deadline). The render
arguments are fuzzed in tests/render/test_fuzz_arguments.py."""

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
from crafted import Crafted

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


# values a lying writer might put anywhere
_LIES = [0, 1, -1, 2**31, 2**63 - 1, -2**40, 1e300, -1e300, float("nan"), float("inf"),
         float("-inf"), 0.5, 1e-30]


def _lie(value, rng):
    """A value in place of `value`: one of :data:`_LIES`, or `value` nudged or scaled."""
    if rng.random() < 0.5:
        return _LIES[int(rng.integers(len(_LIES)))]
    return value * float(rng.choice([-1, 0.5, 2, 1000])) + float(rng.normal())


def _page_table_lie(crafted, rng):
    column = str(rng.choice(["count", "offset", "depth", "box_min", "box_max",
                             "level_box_min", "level_box_max", "error_max", "error_mean"]))
    values = crafted.pages[column]
    index = tuple(int(rng.integers(n)) for n in values.shape)
    with np.errstate(all="ignore"):
        values[index] = np.asarray(_lie(float(values[index]), rng)).astype(values.dtype)
    return f"page table {column}{list(index)}"


def _metadata_lie(crafted, rng):
    """A number, a list or a table of the metadata changed."""
    metadata = crafted.metadata
    choices = [("levels", int(rng.integers(len(metadata["levels"]))),
                str(rng.choice(["points", "error_max", "error_mean", "cutoff"]))),
               ("bounds", str(rng.choice(["min", "max"])), int(rng.integers(3))),
               ("atoms",), ("pages",),
               ("parameters", "max_atoms_per_page")]
    path = choices[int(rng.integers(len(choices)))]
    holder = metadata
    for key in path[:-1]:
        holder = holder[key]
    if rng.random() < 0.15:  # a table emptied instead
        table = str(rng.choice(["element_symbols", "chain_names"]))
        metadata[table] = []
        return f"metadata {table} emptied"
    old = holder[path[-1]]
    holder[path[-1]] = _lie(old if isinstance(old, (int, float)) and old is not None else 1.0,
                            rng)
    return f"metadata {'.'.join(map(str, path))}"


def _point_lie(crafted, rng):
    """One word of one point (a position, or the radius and parent code) changed, and its
    page's checksum recomputed as a writer would."""
    level = int(rng.integers(len(crafted.metadata["levels"])))
    page = int(rng.integers(len(crafted.pages)))
    first = int(crafted.pages["offset"][page, level])
    count = int(crafted.pages["count"][page, level])
    row, word = first + int(rng.integers(count)), int(rng.integers(4))
    with np.errstate(all="ignore"):  # 1e300 as float32 is infinite: a lie too
        value = (np.float32(_lie(1.0, rng)).view(np.uint32) if word < 3 else
                 np.uint32(rng.integers(0, 2**32)))

    def change(points):
        points[row, word] = value
    crafted.change_rows(f"points_{level}", np.dtype("<u4"), change)
    crafted.recompute_page(page, level)
    return f"point word {word} of page {page} level {level}"


def _instance_lie(crafted, rng):
    """One number of one instance's transform changed, its table's checksum recomputed."""
    from preprocess.lodfile import INSTANCE_DTYPE

    copy, row, column = (int(rng.integers(n)) for n in
                         (crafted.metadata["instances"]["count"], 3, 4))

    def change(instances):
        with np.errstate(all="ignore"):
            instances["transform"][copy, row, column] = _lie(
                float(instances["transform"][copy, row, column]), rng)
    crafted.change_rows("instances", np.dtype(INSTANCE_DTYPE), change)
    crafted.recompute_instances()
    return f"instance {copy} transform[{row}][{column}]"


def _crafted_outcomes(intact, tmp_path, lies, seed, cases):
    """Read `cases` copies of `intact`, each with one lie of `lies` and its checksums
    recomputed: each is refused in one line naming it, or read whole (every page and level,
    points finite where drawn) without any other exception."""
    rng = np.random.default_rng(seed)
    results = []
    for case in range(cases):
        crafted = Crafted(intact, tmp_path / f"crafted{case}.lod")
        how = lies[int(rng.integers(len(lies)))](crafted, rng)
        path = crafted.write()
        with deadline(DEADLINE_S, f"case {case} ({how})"):
            try:
                contents = lod_contents(path)
            except InputError as error:
                message = str(error)
                assert message.startswith(f"{path}: ") and "\n" not in message, (how, message)
                results.append("refused")
            else:
                assert all(np.isfinite(points.view("<f4")[:, :3]).all()
                           for points in contents[5::3]), how
                results.append("read")
        path.unlink()
    return results


@pytest.mark.slow
def test_lod_files_that_lie_with_valid_checksums_are_refused_or_read_whole(tmp_path):
    flat = tmp_path / "flat.lod"
    build_lod(data_file("1f2n.pdb"), flat, max_atoms_per_page=2000)
    results = _crafted_outcomes(flat, tmp_path, [_page_table_lie, _metadata_lie, _point_lie],
                                seed=28, cases=100)
    assert results.count("refused") > 0.5 * len(results)
    instanced = tmp_path / "instanced.lod"
    build_lod(data_file("1f2n.cif"), instanced, assembly="1", max_atoms_per_page=2000)
    results = _crafted_outcomes(instanced, tmp_path, [_instance_lie, _page_table_lie],
                                seed=29, cases=40)
    assert "refused" in results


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
