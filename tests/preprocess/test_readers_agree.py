"""The two mmCIF readers, biotite's whole-file one (``read_structure``) and the chunked one
(``build --memory-limit``), agree on every file: the same atoms, or both refuse it in one
line that names the file (the same line where a file is ambiguous: a column given twice, a
category given in two places). Over the real mmCIF files and a seeded corpus of damaged
copies of 1f2n."""

import gzip
import re

import numpy as np
import pytest

from preprocess.errors import InputError
from preprocess.formats.cif_chunks import CIFChunks
from preprocess.structure import joined_atoms, read_structure

from conftest import data_file

REAL = ["1f2n.cif", "1cd3.cif", "1M4X.cif", "1RB8.cif.gz", "1sva.cif.gz", "4v5a.cif.gz"]
CASES = 120  # damaged copies of 1f2n's first atoms
SEED = 28


def _per_atom(atoms):
    """What a reader gives, atom by atom, as names rather than codes (the two readers order
    their tables differently): position and radius, element, chain, residue number and
    name, entity and B-factor."""
    def named(codes, table):
        return None if codes is None else np.array(table, object)[codes]

    return {"position": atoms.position, "radius": atoms.radius,
            "element": named(atoms.element, atoms.element_symbols),
            "chain": named(atoms.chain, atoms.chain_names), "residue": atoms.residue,
            "residue_name": named(atoms.residue_name, atoms.residue_names),
            "entity": named(atoms.entity, atoms.entities), "b_factor": atoms.b_factor}


def _outcome(read, path):
    """The per-atom fields `read(path)` gives, or ``("refused", line)``; any other exception
    fails the test."""
    try:
        return _per_atom(read(path))
    except InputError as error:
        line = str(error)
        assert line.startswith(f"{path}: ") and "\n" not in line, line
        return ("refused", line)


def _in_memory(path):
    return read_structure(path)


def _in_chunks(path):
    return joined_atoms(CIFChunks(path).chunks())


def _agree(path, same_line=False):
    whole, chunked = _outcome(_in_memory, path), _outcome(_in_chunks, path)
    if isinstance(whole, tuple) or isinstance(chunked, tuple):
        assert isinstance(whole, tuple) and isinstance(chunked, tuple), (whole, chunked)
        if same_line:
            assert whole == chunked
        return "refused"
    assert whole.keys() == chunked.keys()
    for name in whole:
        if whole[name] is None or chunked[name] is None:
            assert whole[name] is chunked[name], name
        else:
            assert np.array_equal(whole[name], chunked[name]), name
    return "read"


@pytest.mark.slow
@pytest.mark.parametrize("name", REAL)
def test_the_real_files_read_the_same_both_ways(name):
    assert _agree(data_file(name)) == "read"


def _small_1f2n():
    """1f2n.cif with its atom_site loop cut to its first 400 rows."""
    lines = data_file("1f2n.cif").read_text().splitlines(keepends=True)
    rows = [i for i, line in enumerate(lines) if line.startswith(("ATOM", "HETATM"))]
    return "".join(lines[:rows[0] + 400] + lines[rows[-1] + 1:])


def _loop(text):
    """The atom_site loop's header lines and rows of `text`, and where they are."""
    lines = text.splitlines(keepends=True)
    header = [i for i, line in enumerate(lines) if line.startswith("_atom_site.")]
    rows = [i for i, line in enumerate(lines) if line.startswith(("ATOM", "HETATM"))]
    return lines, header, rows


def _column_twice(text, rng):
    lines, header, rows = _loop(text)
    name = lines[header[int(rng.integers(len(header)))]]
    lines.insert(header[-1] + 1, name)
    for i in rows:
        lines[i + 1] = lines[i + 1].rstrip("\n").rstrip() + " 1.0 \n"
    return "".join(lines)


def _second_loop(text, rng):
    lines, header, rows = _loop(text)
    copied = ["#\n", "loop_\n", *(lines[i] for i in header),
              *(lines[i] for i in rows[:int(rng.integers(1, 20))])]
    end = rows[-1] + 1
    return "".join(lines[:end] + copied + lines[end:])


def _row_token(text, rng):
    """A row with a value more, or one less."""
    lines, _, rows = _loop(text)
    i = rows[int(rng.integers(len(rows)))]
    tokens = lines[i].split()
    if rng.random() < 0.5:
        tokens.insert(int(rng.integers(len(tokens))), "7")
    else:
        del tokens[int(rng.integers(len(tokens)))]
    lines[i] = " ".join(tokens) + "\n"
    return "".join(lines)


def _column_dropped(text, rng):
    """A column's name left out of the header (its values still there)."""
    lines, header, _ = _loop(text)
    del lines[header[int(rng.integers(len(header)))]]
    return "".join(lines)


def _column_renamed(text, rng):
    lines, header, _ = _loop(text)
    i = header[int(rng.integers(len(header)))]
    lines[i] = lines[i].replace("_atom_site.", "_atom_site.x", 1)
    return "".join(lines)


def _bytes_flipped(text, rng):
    data = bytearray(text.encode())
    for offset in rng.integers(0, len(data), int(rng.integers(1, 5))):
        data[offset] = int(rng.choice(list(b" 0123456789.-?'\"#_;\nxAZ")))
    return data.decode("utf-8", "replace")


def _cut_short(text, rng):
    return text[:int(rng.integers(len(text) // 2, len(text)))]


DAMAGE = [_column_twice, _second_loop, _row_token, _column_dropped, _column_renamed,
          _bytes_flipped, _cut_short]


@pytest.mark.slow
def test_damaged_files_read_the_same_both_ways_or_are_refused_by_both(tmp_path):
    rng = np.random.default_rng(SEED)
    clean = _small_1f2n()
    outcomes = {damage.__name__: [] for damage in DAMAGE}
    for case in range(CASES):
        damage = DAMAGE[case % len(DAMAGE)]
        path = tmp_path / f"case{case}.cif"
        path.write_text(damage(clean, rng))
        outcomes[damage.__name__].append(_agree(path))
    # the ambiguous ones are refused, each reader with the same line
    assert set(outcomes["_column_twice"]) == set(outcomes["_second_loop"]) == {"refused"}


@pytest.mark.parametrize("damage, problem", [
    (_column_twice, "column atom_site."), (_second_loop, "category atom_site given twice")])
def test_an_ambiguous_file_is_one_line_naming_what_is_twice(tmp_path, damage, problem):
    path = tmp_path / "ambiguous.cif.gz"
    with gzip.open(path, "wt") as file:
        file.write(damage(_small_1f2n(), np.random.default_rng(1)))
    assert _agree(path, same_line=True) == "refused"
    with pytest.raises(InputError, match=re.escape(f"{path}: cannot be read as mmCIF: {problem}")):
        read_structure(path)


@pytest.mark.parametrize("twice, problem", [("column", "column atom_site.Cartn_x given twice"),
                                            ("category", "category atom_site given twice")])
def test_an_ambiguous_binarycif_file_is_one_line(tmp_path, twice, problem):
    import msgpack

    content = msgpack.unpackb(data_file("1f2n.bcif").read_bytes(), raw=False)
    categories = content["dataBlocks"][0]["categories"]
    atom_site = next(c for c in categories if c["name"] == "_atom_site")
    if twice == "column":
        atom_site["columns"].append(next(c for c in atom_site["columns"]
                                         if c["name"] == "Cartn_x"))
    else:
        categories.append(atom_site)
    path = tmp_path / "ambiguous.bcif"
    path.write_bytes(msgpack.packb(content))
    with pytest.raises(InputError, match=re.escape(
            f"{path}: cannot be read as BinaryCIF: {problem}")):
        read_structure(path)
