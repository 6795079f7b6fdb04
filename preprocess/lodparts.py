"""
What every way of building a ``.lod`` file shares: the options a build is given
(:class:`BuildOptions`), one page's levels packed as they are stored (:func:`pack_page`), the
page table (:func:`page_summary`, :func:`page_table`), the metadata (:func:`file_metadata`,
:func:`entity_table`, :func:`b_factor_table`, :func:`visibility_table`, :func:`atom_bounds`,
:func:`described_file`) and
the check every build makes of its atoms before it computes anything
(:func:`check_positions`).

The builds are peers on top of this module: in memory (:mod:`.inmemory`), out of core
(:mod:`.outofcore`), with their pages clustered in local workers or on Dask
(:mod:`.clustering`, :mod:`.distributed`). :mod:`.build` is the one place that decides which
runs. Whichever does, the file is the same byte for byte.
"""

import hashlib
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__
from .errors import InputError
from .formats import MAX_ASSEMBLY_ATOMS, MAX_COORDINATE
from .instancing import round_outward
from .levels import CUTOFFS, DEFAULT_RADIUS_RULE, METHODS, RADIUS_RULES, page_levels
from .lodfile import OPTIONAL_ATOM_FIELDS, VERSION_FLAT, page_dtype, page_level_crc
from .octree import MAX_ATOMS_PER_PAGE
from .pointcode import RADIUS_MAX, RADIUS_MIN, pack_points, unpack_points
from .visibility import CELL_ANGSTROM, DIRECTIONS, visible_fraction

__all__ = ["DEFAULT_METHOD", "N_LEVELS", "BuildOptions", "pack_page", "page_summary",
           "page_table", "displacement_section", "file_metadata", "entity_table",
           "b_factor_table", "visibility_table", "visibility_crc",
           "atom_bounds", "described_file", "file_sha256", "check_positions",
           "MEASURED_FIELDS", "READ_OPTIONAL_FIELDS"]

#: Linkage used unless asked otherwise; chosen from `make bench-preprocess`
#: (docs/benchmarks.md).
DEFAULT_METHOD = "centroid"
#: Levels of every page: the atoms, one per cut of :data:`.levels.CUTOFFS`, one sphere.
N_LEVELS = len(CUTOFFS) + 2
#: The optional per-atom fields a build measures as it clusters each page
#: (:func:`pack_page`), which every file built since has; the others come with the atoms read.
MEASURED_FIELDS = ("visibility",)
READ_OPTIONAL_FIELDS = tuple(name for name in OPTIONAL_ATOM_FIELDS if name not in MEASURED_FIELDS)


@dataclass(frozen=True)
class BuildOptions:
    """
    What a build is asked for: what to read, how to divide and cluster it, and where to
    cluster it. Checked when made (:class:`~.errors.InputError`, one line naming the
    option), so that nothing is read with an option that cannot work.

    Attributes
    ----------
    assembly : str, optional
        Biological assembly to expand; the deposited model when None.
    model : int
        Model number, from 1 (an ensemble's rows name their own models).
    max_atoms_per_page : int
        1 .. 32768 (parent ids have 15 bits).
    method : str
        Linkage, one of :data:`.levels.METHODS`.
    jobs : int
        Clustering worker processes (the workers of a ``"local"`` Dask cluster).
    max_atoms : int
        The most atoms an assembly may expand to (refused before its copies are made); for an
        instanced build, the most its prototypes may hold.
    altloc : {"first", "occupancy", "all"}
        Atoms at alternate locations: the first location of each residue, the one of highest
        occupancy, or every one as an atom of its own.
    radius_rule : str
        How a coarse point's radius follows from its atoms, one of :data:`.levels.RADIUS_RULES`.
    scheduler : str, optional
        Cluster on ``dask.distributed``: ``"local"`` or ``"tcp://HOST:PORT"``; None clusters
        in local processes.
    flatten : bool
        Store every copy of `assembly` as atoms of its own instead of as instances.
    memory_limit : int, optional
        Bytes of memory the build may hold: out of core (:mod:`.outofcore`); None builds in
        memory.
    """

    assembly: str = None
    model: int = 1
    max_atoms_per_page: int = MAX_ATOMS_PER_PAGE
    method: str = DEFAULT_METHOD
    jobs: int = 1
    max_atoms: int = MAX_ASSEMBLY_ATOMS
    altloc: str = "first"
    radius_rule: str = DEFAULT_RADIUS_RULE
    scheduler: str = None
    flatten: bool = False
    memory_limit: int = None

    def __post_init__(self):
        if not 1 <= self.max_atoms_per_page <= MAX_ATOMS_PER_PAGE:
            raise InputError(f"--max-atoms-per-page must lie in 1..{MAX_ATOMS_PER_PAGE} (got "
                             f"{self.max_atoms_per_page}): parent ids have 15 bits")
        if self.method not in METHODS:
            raise InputError(f"unknown clustering method '{self.method}' (choose from "
                             f"{', '.join(METHODS)})")
        if self.radius_rule not in RADIUS_RULES:
            raise InputError(f"unknown radius rule '{self.radius_rule}' "
                             f"(choose from {', '.join(RADIUS_RULES)})")
        if self.jobs < 1:
            raise InputError(f"--jobs must be at least 1 (got {self.jobs})")


def pack_page(page_position, page_radius, method, radius_rule):
    """
    Levels of one page, packed as they are stored: a dict of per-level lists (``points``,
    ``atom``, ``crc``, ``level_box_min``, ``level_box_max``, ``error_max``, ``error_mean``,
    ``displacement_mean``) and the ``visibility`` of its atoms (u1, 0..255 for the share
    seen from outside the page, :func:`.visibility.visible_fraction`).

    `page_position` (float32, shape (n, 3), Å) and `page_radius` (float32, shape (n,), Å)
    are the page's atoms; the local workers and the Dask tasks both call this, so that the
    file does not depend on where a page was clustered.
    """
    levels = page_levels(page_position, page_radius, method, radius_rule=radius_rule)
    points, atom, crc, box_min, box_max = [], [], [], [], []
    for number, level in enumerate(levels):
        # level 0 keeps the atoms' own float32 coordinates bit for bit
        position = page_position if number == 0 else level.position
        packed = pack_points(position, level.radius, level.parent, level.heir)
        drawn_position, drawn_radius, _, _ = unpack_points(packed)
        drawn_position = drawn_position.astype(np.float64)
        drawn_radius = drawn_radius.astype(np.float64)[:, None]
        box_min.append(round_outward((drawn_position - drawn_radius).min(axis=0), -np.inf))
        box_max.append(round_outward((drawn_position + drawn_radius).max(axis=0), np.inf))
        representative = level.atom.astype("<u2")
        points.append(packed)
        atom.append(representative)
        crc.append(page_level_crc(packed, representative))
    return {
        "points": points, "atom": atom, "crc": crc,
        "level_box_min": box_min, "level_box_max": box_max,
        "error_max": [level.error_max for level in levels],
        "error_mean": [level.error_mean for level in levels],
        "displacement_mean": [level.displacement_mean for level in levels],
        "visibility": np.rint(255 * visible_fraction(page_position, page_radius)).astype("u1"),
    }


# What the page table keeps of a clustered page besides its point counts.
_LEVEL_COLUMNS = ("error_max", "error_mean", "crc", "level_box_min", "level_box_max")


def page_summary(page):
    """What the page table and the ``displacement`` section need of a :func:`pack_page`
    result: the point count of each level and the per-level columns, without the points."""
    return {"count": [len(points) for points in page["points"]],
            **{name: page[name] for name in (*_LEVEL_COLUMNS, "displacement_mean")}}


def displacement_section(pages):
    """
    The ``displacement`` section of clustered pages (their :func:`page_summary`): the mean
    displacement of each page's atoms at each level (Å, f4, (pages, levels)), and the
    metadata's ``displacement`` table that comes with it (its CRC-32).
    """
    values = np.array([page["displacement_mean"] for page in pages], "<f4").reshape(
        -1, N_LEVELS)
    return values, {"crc": zlib.crc32(values.tobytes())}


def page_table(pages, page_depth, atom_crc):
    """The page table (:func:`.lodfile.page_dtype`) of clustered pages: `pages` are their
    :func:`page_summary`, `page_depth` their octree depths and `atom_crc` the CRC of each
    page's atom fields (:func:`.lodfile.atom_fields_crc`)."""
    table = np.zeros(len(pages), page_dtype(N_LEVELS))
    table["depth"] = page_depth
    counts = np.array([page["count"] for page in pages], np.int64).reshape(-1, N_LEVELS)
    table["count"] = counts
    table["offset"] = np.cumsum(counts, axis=0) - counts
    for name in _LEVEL_COLUMNS:
        table[name] = [page[name] for page in pages]
    table["box_min"] = table["level_box_min"].min(axis=1)
    table["box_max"] = table["level_box_max"].max(axis=1)
    table["atom_crc"] = atom_crc
    return table


def file_metadata(n_atoms, atom_tables, table, source, options, read=None):
    """
    The file's metadata, without the instanced build's entries and the section list.

    Parameters
    ----------
    n_atoms : int
    atom_tables : dict
        What the atom fields index: ``element_symbols``, ``chain_names`` and the optional
        tables the atoms have (:data:`.lodfile.OPTIONAL_TABLES`).
    table : ndarray
        The page table (:func:`page_table`); ``bounds`` are its level-0 boxes' (an instanced
        file replaces them with its copies').
    source : dict
        The ``source`` metadata (:func:`described_file`, or a script's own).
    options : BuildOptions
    read : ReadReport, optional
        What reading the structure found (:class:`.structure.ReadReport`); None for atoms
        not read from a file.
    """
    counts = table["count"].astype(np.int64)
    atom_counts = counts[:, 0]
    levels = []
    for level in range(N_LEVELS):
        levels.append({
            "level": level,
            "points": int(counts[:, level].sum()),
            "cutoff": None if level in (0, N_LEVELS - 1) else CUTOFFS[level - 1],
            "error_max": float(table["error_max"][:, level].max()),
            "error_mean": float(np.average(table["error_mean"][:, level], weights=atom_counts)),
        })
    return {
        "format": "molod-lod",
        "version": VERSION_FLAT,
        "created_by": f"molod preprocess {__version__}",
        "source": source,
        "assembly": options.assembly,
        "assembly_name": "" if read is None else read.assembly_name,
        "model": options.model,
        "altloc": None if read is None else read.altlocs.as_dict(),
        "parameters": {
            "max_atoms_per_page": options.max_atoms_per_page,
            "method": options.method,
            "cutoffs": list(CUTOFFS),
            # files without it were built with thesis eq. 3.2 (molod preprocess < 0.3)
            "radius_rule": options.radius_rule,
            "radius_code": {"scale": "log", "min": RADIUS_MIN, "max": RADIUS_MAX, "bits": 16},
        },
        "atoms": n_atoms,
        "pages": len(table),
        "levels": levels,
        **atom_tables,
        "pages_crc": zlib.crc32(table.tobytes()),
        "bounds": atom_bounds(table["level_box_min"][:, 0], table["level_box_max"][:, 0]),
    }


def entity_table(entities):
    """The metadata's ``entities``: (id, description) pairs as dicts."""
    return [{"id": str(entity_id), "description": str(description)}
            for entity_id, description in entities]


def b_factor_table(p5, p95, low, high):
    """The metadata's ``b_factor``: 5th and 95th percentiles, least and greatest (Å²)."""
    return {"p5": float(p5), "p95": float(p95), "min": float(low), "max": float(high)}


def visibility_table(page_crcs):
    """The metadata's ``visibility``: how the ``visibility`` section was measured (the
    directions of :data:`.visibility.DIRECTIONS`, each both ways, and the grid's cell, Å),
    and the CRC-32 of the ``visibility_crc`` section, `page_crcs` (uint32, (pages,): each
    page's :func:`visibility_crc`)."""
    return {"directions": 2 * len(DIRECTIONS), "cell_angstrom": CELL_ANGSTROM,
            "crc": zlib.crc32(np.asarray(page_crcs, "<u4").tobytes())}


def visibility_crc(visibility):
    """The CRC-32 of one page's ``visibility`` (u1, (atoms,)), as ``visibility_crc`` holds it."""
    return zlib.crc32(np.ascontiguousarray(visibility, "u1").tobytes())


def atom_bounds(low, high):
    """The metadata's ``bounds`` of boxes (Å, (n, 3) each): those of the atoms' spheres
    (the pages' level-0 boxes), what a view is framed by."""
    return {"min": np.min(low, axis=0).tolist(), "max": np.max(high, axis=0).tolist()}


def described_file(path):
    """The ``source`` metadata of a structure file: its path, name, size and SHA-256."""
    path = Path(path)
    return {"path": str(path.resolve()), "name": path.name, "bytes": path.stat().st_size,
            "sha256": file_sha256(path)}


def file_sha256(path):
    """SHA-256 of a file's bytes, as hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def check_positions(position, name, first=0):
    """Refuse atoms a ``.lod`` cannot hold: not finite, or beyond ±:data:`MAX_COORDINATE` Å.
    The readers name the first such atom of a file; atoms from a script are checked here,
    before anything is computed or written. `first` is the index of the first of them
    (a chunk's place in the whole)."""
    outside = ~(np.abs(position) <= MAX_COORDINATE).all(axis=1)  # NaN compares False
    if outside.any():
        raise InputError(f"{name}: {int(outside.sum())} atom(s) not finite or beyond "
                         f"±{MAX_COORDINATE:g} Å (first: atom "
                         f"{first + int(np.flatnonzero(outside)[0])})")
