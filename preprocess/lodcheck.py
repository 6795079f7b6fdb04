"""
What a ``.lod`` file must satisfy beyond its checksums.

The CRCs catch damage; they do not catch a file whose writer was wrong or hostile (a CRC is
easy to recompute). Opening a file checks its metadata against :data:`SCHEMA` and its page
table against its sections (:func:`check_metadata`, :func:`check_sections`,
:func:`check_page_table`), so that no count, offset or shape read from the file can make a
reader allocate or index beyond the file; reading a page checks the indices it holds
(:func:`check_page_level`, :func:`check_atom_fields`) once, with its CRC.

Each check raises :class:`FileDefect` with a short reason; :class:`~.lodfile.LodFile` words
it as one line naming the file.
"""

import math

import numpy as np

from .instancing import rotation_deviation
from .pointcode import MAX_PARENT_ID, unpack_points

__all__ = ["FileDefect", "SCHEMA", "OPTIONAL_PARAMETERS", "OPTIONAL_SCHEMA", "INSTANCED_SCHEMA",
           "MAX_LEVELS", "MAX_INSTANCES", "check_metadata", "check_sections", "check_page_table",
           "check_page_level", "check_points_in_box", "check_atom_fields", "check_displacement",
           "check_instances"]

#: The most levels a file may have (the build writes 7).
MAX_LEVELS = 32
#: The most atoms a page may hold (parent ids have 15 bits).
MAX_PAGE_ATOMS = MAX_PARENT_ID + 1


class FileDefect(ValueError):
    """A part of a ``.lod`` file that is not what a molod build writes."""


_NUMBER = (int, float)
_INT_LIMIT = 1 << 62  # sizes and offsets beyond it cannot belong to a file
_OPTIONAL_STRING = (str, type(None))
#: The metadata's required fields: a type (or tuple of types), a dict for a nested object,
#: or a one-element list for a list whose every item has that schema. Other fields are
#: allowed and ignored.
SCHEMA = {
    "format": str,
    "version": int,
    "source": {},
    "assembly": _OPTIONAL_STRING,
    "model": int,
    "parameters": {"max_atoms_per_page": int, "method": str, "cutoffs": [_NUMBER]},
    "atoms": int,
    "pages": int,
    "levels": [{"level": int, "points": int, "cutoff": (int, float, type(None)),
                "error_max": _NUMBER, "error_mean": _NUMBER}],
    "bounds": {"min": [_NUMBER], "max": [_NUMBER]},
    "element_symbols": [str],
    "chain_names": [str],
    "pages_crc": int,
    "sections": {},
}
#: Optional fields of ``parameters``, checked where a file has them: ``radius_rule`` (absent
#: from files built before molod preprocess 0.3, which used thesis eq. 3.2).
OPTIONAL_PARAMETERS = {"radius_rule": str}
#: The optional metadata tables, checked like :data:`SCHEMA` where a file has them. Each comes
#: with one optional per-atom section (:data:`.lodfile.OPTIONAL_ATOM_FIELDS`): residue names
#: (indexed by ``residue_name``), entities (by ``entity``), the B-factors' percentiles
#: (Å², of the ``b_factor`` section) and how the ``visibility`` section was measured (the
#: directions and the grid's cell in Å, :mod:`.visibility`, and the CRC-32 of the per-page
#: CRCs of the ``visibility_crc`` section that comes with it; molod preprocess 0.5). Files
#: built before they existed have none of them. The ``displacement`` table comes with the
#: per-page section of that name (:data:`.lodfile.OPTIONAL_PAGE_SECTIONS`): its CRC-32.
OPTIONAL_SCHEMA = {
    "residue_names": [str],
    "entities": [{"id": str, "description": str}],
    "b_factor": {"p5": _NUMBER, "p95": _NUMBER, "min": _NUMBER, "max": _NUMBER},
    "visibility": {"directions": int, "cell_angstrom": _NUMBER, "crc": int},
    "displacement": {"crc": int},
}
#: The fields of an instanced file (version 2), checked like :data:`SCHEMA`: each prototype's
#: page range, atoms, chains and instances, and the instances' count and atoms (every copy's).
INSTANCED_SCHEMA = {
    "prototypes": [{"pages": [int], "atoms": int, "chains": [str], "instances": int}],
    "instances": {"count": int, "atoms": int, "crc": int},
}
#: The most instances a file may have (each is one row of its instance table; 10⁶ copies of
#: the largest page are 3·10¹⁰ atoms).
MAX_INSTANCES = 1_000_000
#: How far from a rotation an instance's linear part may be (largest element of RRᵀ − I):
#: spheres stay spheres only under rotations.
ROTATION_TOLERANCE = 1e-3
#: The farthest an instance may move its prototype (Å): no structure reaches it.
MAX_TRANSLATION = 1e7
#: The farthest from the origin a file's atoms may lie (Å): a model's ±10⁶ Å
#: (:data:`.formats.MAX_COORDINATE`) moved by an instance's :data:`MAX_TRANSLATION`.
MAX_EXTENT = 1.1e7
#: How far inside its atoms' spheres a flattened file's bounds may lie (Å): files of molod
#: preprocess < 0.4 give the atoms' centres, a van der Waals radius (at most 3 Å) inside.
BOUNDS_INSET = 5.0
#: The most entries of a table indexed by a two-byte code.
_U2_TABLE = 1 << 16


def check_metadata(metadata, version=1):
    """
    Check the decoded metadata against :data:`SCHEMA` and its own consistency; that of a
    file of `version` 2 (instanced; the header's) against :data:`INSTANCED_SCHEMA` too.

    Raises
    ------
    FileDefect
        Naming the first field that is missing, of the wrong type or out of range.
    """
    _conform(metadata, SCHEMA, "metadata")
    if metadata["format"] != "molod-lod":
        raise FileDefect(f"format is '{metadata['format']}', not 'molod-lod'")
    if metadata["version"] != version:
        raise FileDefect(f"version is {metadata['version']}, the header's {version}")
    instanced = [key for key in INSTANCED_SCHEMA if key in metadata]
    if version == 2:
        _conform(metadata, INSTANCED_SCHEMA, "metadata")
        # the sizes of the instance sections follow from these: none may be negative
        if not (1 <= metadata["instances"]["count"] <= MAX_INSTANCES and all(
                1 <= p["instances"] <= MAX_INSTANCES and p["atoms"] >= 1
                for p in metadata["prototypes"])):
            raise FileDefect("instance or prototype counts out of range")
    elif instanced:
        raise FileDefect(f"{instanced[0]} in a version {version} file")
    levels = metadata["levels"]
    if not 1 <= len(levels) <= MAX_LEVELS:
        raise FileDefect(f"{len(levels)} levels (a file has 1 to {MAX_LEVELS})")
    if [level["level"] for level in levels] != list(range(len(levels))):
        raise FileDefect("levels are not numbered 0, 1, 2, ...")
    if metadata["pages"] < 1 or metadata["atoms"] < 1:
        raise FileDefect("no pages or no atoms")
    if not all(metadata["pages"] <= level["points"] <= metadata["atoms"] for level in levels):
        raise FileDefect("a level has fewer points than pages, or more than atoms")
    if len(metadata["element_symbols"]) > 256:  # element codes are one byte
        raise FileDefect(f"{len(metadata['element_symbols'])} element symbols (at most 256)")
    if not metadata["element_symbols"] or not metadata["chain_names"]:
        raise FileDefect("no element symbols or no chain names (every atom has one of each)")
    for key, kind in OPTIONAL_PARAMETERS.items():
        if key in metadata["parameters"] and not isinstance(metadata["parameters"][key], kind):
            raise FileDefect(f"parameters.{key} is not a {kind.__name__}")
    for key, schema in OPTIONAL_SCHEMA.items():
        if key in metadata:
            _conform(metadata[key], schema, key)
    for key in ("residue_names", "entities"):  # codes of two bytes
        if len(metadata.get(key, ())) > _U2_TABLE:
            raise FileDefect(f"{len(metadata[key])} {key} (at most {_U2_TABLE})")
    if "visibility" in metadata and not (metadata["visibility"]["directions"] >= 1
                                         and metadata["visibility"]["cell_angstrom"] > 0):
        raise FileDefect("visibility: no directions, or a cell that is not positive")
    if "b_factor" in metadata and not (metadata["b_factor"]["min"] <= metadata["b_factor"]["p5"]
                                       <= metadata["b_factor"]["p95"]
                                       <= metadata["b_factor"]["max"]):
        raise FileDefect("b_factor percentiles are not ordered (min <= p5 <= p95 <= max)")
    for end in ("min", "max"):
        values = metadata["bounds"][end]
        if len(values) != 3 or not all(math.isfinite(v) for v in values):
            raise FileDefect(f"bounds.{end} is not three finite numbers")
        if max(abs(v) for v in values) > MAX_EXTENT:
            raise FileDefect(f"bounds.{end} lies beyond ±{MAX_EXTENT:g} Å")
    if not all(low <= high for low, high in zip(metadata["bounds"]["min"],
                                                metadata["bounds"]["max"])):
        raise FileDefect("bounds.min lies above bounds.max")
    for level in levels:
        if not 0 <= level["error_mean"] <= level["error_max"] * (1 + 1e-6) + 1e-9:
            raise FileDefect(f"level {level['level']}: errors not 0 <= mean <= max")
    for name, spec in metadata["sections"].items():
        _conform(spec, {"offset": int, "shape": [int]}, f"sections.{name}")
        if not isinstance(spec.get("dtype"), (str, list)):
            raise FileDefect(f"sections.{name}.dtype is missing or malformed")


def check_sections(specs, expected, start, end, optional=None):
    """
    Check the file's section table against what its metadata implies.

    Parameters
    ----------
    specs : dict
        The metadata's ``sections``: name -> {"offset", "dtype", "shape"}.
    expected : dict
        Section name -> (numpy dtype, shape) that the metadata implies.
    start, end : int
        The byte range sections may occupy (after the header, before the metadata).
    optional : dict, optional
        Optional section name -> the metadata table it needs; one listed without being
        `expected` (its table is missing) is refused.

    Raises
    ------
    FileDefect
        A section missing, of another dtype or shape, or outside the range or overlapping
        another, or an optional section without its table.
    """
    missing = [name for name in expected if name not in specs]
    if missing:
        raise FileDefect(f"section {missing[0]} is missing")
    optional = optional or {}
    stray = [name for name in optional if name in specs and name not in expected]
    if stray:
        raise FileDefect(f"section {stray[0]} without its table {optional[stray[0]]}")
    extents = []
    for name, (dtype, shape) in expected.items():
        spec = specs[name]
        described = dtype.descr if dtype.names else dtype.str
        if _as_json(spec["dtype"]) != _as_json(described):
            raise FileDefect(f"section {name} has the wrong dtype")
        if tuple(spec["shape"]) != shape:
            raise FileDefect(f"section {name} has shape {spec['shape']}, not {list(shape)}")
        offset, size = spec["offset"], int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
        if offset < start or offset + size > end:
            raise FileDefect(f"section {name} lies outside the file's data")
        extents.append((offset, offset + size, name))
    extents.sort()
    for (_, stop, name), (offset, _, after) in zip(extents, extents[1:]):
        if offset < stop:
            raise FileDefect(f"sections {name} and {after} overlap")


def check_page_table(pages, metadata):
    """
    Check the page table's counts and offsets against the sections they index, and its boxes.

    Parameters
    ----------
    pages : ndarray of :func:`~.lodfile.page_dtype`, shape=(n_pages,)
    metadata : dict
        Checked by :func:`check_metadata` (its level sizes match the sections).

    Raises
    ------
    FileDefect
        Pages that are not laid out page after page in every level, a level larger than the
        one below it, a page of more than :data:`MAX_PAGE_ATOMS` atoms or not one sphere at
        the last level, boxes that are not finite and ordered or a page's box that is not its
        levels' together, errors that are not finite and non-negative, or (a flattened file)
        bounds that are not its atoms'.
    """
    counts = pages["count"].astype(np.int64)
    offsets = pages["offset"].astype(np.int64)
    level_points = [level["points"] for level in metadata["levels"]]
    if counts.sum(axis=0).tolist() != level_points:
        raise FileDefect("page counts do not add up to the levels' points")
    if counts[:, 0].sum() != metadata["atoms"]:
        raise FileDefect("page counts do not add up to the atoms")
    if not np.array_equal(offsets, np.cumsum(counts, axis=0) - counts):
        raise FileDefect("page offsets do not follow the page counts")
    if (counts[:, 0] > MAX_PAGE_ATOMS).any() or (counts[:, -1] != 1).any():
        raise FileDefect(f"a page of more than {MAX_PAGE_ATOMS} atoms, or not one sphere at "
                         "the last level")
    if (counts < 1).any() or (np.diff(counts, axis=1) > 0).any():
        raise FileDefect("a level of a page is empty or larger than the level below it")
    for low, high in (("box_min", "box_max"), ("level_box_min", "level_box_max")):
        if not (np.isfinite(pages[low]).all() and np.isfinite(pages[high]).all()
                and (pages[low] <= pages[high]).all()):
            raise FileDefect(f"page boxes ({low}) are not finite or not ordered")
    # a page's box is its levels' boxes together: culling and framing read the one, the
    # points lie in the others (checked against each point by --verify)
    if not (np.array_equal(pages["box_min"], pages["level_box_min"].min(axis=1))
            and np.array_equal(pages["box_max"], pages["level_box_max"].max(axis=1))):
        raise FileDefect("page boxes are not their levels' boxes together")
    for name in ("error_max", "error_mean"):
        if not (np.isfinite(pages[name]).all() and (pages[name] >= 0).all()):
            raise FileDefect(f"page errors ({name}) are not finite and non-negative")
    if metadata["version"] == 1:  # a flattened file's bounds are its atoms' (instanced:
        # its copies', which cost one transform per copy and page to find)
        low = pages["level_box_min"][:, 0].min(axis=0)
        high = pages["level_box_max"][:, 0].max(axis=0)
        inward_min = np.asarray(metadata["bounds"]["min"]) - low
        inward_max = high - np.asarray(metadata["bounds"]["max"])
        slack = 1e-3 + 1e-6 * np.maximum(np.abs(low), np.abs(high))
        # the atoms' spheres' box (molod preprocess >= 0.4), or their centres' (before)
        if not ((-slack <= inward_min) & (inward_min <= BOUNDS_INSET)
                & (-slack <= inward_max) & (inward_max <= BOUNDS_INSET)).all():
            raise FileDefect("bounds are not those of the pages' atoms")


def check_page_level(points, atom, page_counts, level):
    """
    Check the indices one page's level holds, and that its points lie somewhere.

    Parameters
    ----------
    points : ndarray, dtype=uint32, shape=(k, 4)
    atom : ndarray, dtype=uint16, shape=(k,)
    page_counts : ndarray, dtype=int, shape=(n_levels,)
        The page's points per level.
    level : int

    Raises
    ------
    FileDefect
        A representative atom beyond the page's atoms, a parent beyond the next level's
        points, or a position that is not finite.
    """
    if len(atom) and int(atom.max()) >= page_counts[0]:
        raise FileDefect(f"level {level}: representative atom out of range")
    if level + 1 < len(page_counts) and len(points):
        parent = (points[:, 3] >> 16) & MAX_PARENT_ID
        if int(parent.max()) >= page_counts[level + 1]:
            raise FileDefect(f"level {level}: parent id out of range")
    if not np.isfinite(points[:, :3].view("<f4")).all():
        raise FileDefect(f"level {level}: position not finite")


def check_points_in_box(points, box_min, box_max, level):
    """
    Check that one page's level lies in its box, sphere by sphere, as the build made the
    box (outward of every drawn sphere): what culling, LOD and occlusion rely on, and what
    only a look at every point can find (``info --verify``).

    Parameters
    ----------
    points : ndarray, dtype=uint32, shape=(k, 4)
    box_min, box_max : ndarray, shape=(3,)
        The level's box in the page table, Å.
    level : int

    Raises
    ------
    FileDefect
        A sphere reaches outside the box.
    """
    position, radius, _, _ = unpack_points(points)
    position = position.astype(np.float64)
    radius = radius.astype(np.float64)[:, None]
    # float32 rounding of the box's own sum: a few ulps of its largest coordinate
    slack = 1e-6 * max(1.0, float(np.abs(np.r_[box_min, box_max]).max()))
    if ((position - radius < np.asarray(box_min, np.float64) - slack).any()
            or (position + radius > np.asarray(box_max, np.float64) + slack).any()):
        raise FileDefect(f"level {level}: a sphere outside its box")


def check_atom_fields(fields, n_elements, n_chains, n_residue_names=0, n_entities=0):
    """
    Check one page's element codes and chain indices against the metadata's tables, and its
    optional fields where it has them: residue name codes and entity indices against their
    tables, B-factors finite.

    Parameters
    ----------
    fields : dict
        Field name -> its values on the page (:data:`.lodfile.ATOM_FIELDS`, and those of
        :data:`.lodfile.OPTIONAL_ATOM_FIELDS` the file has).
    n_elements, n_chains, n_residue_names, n_entities : int
        Lengths of the tables the fields index.

    Raises
    ------
    FileDefect
        A code or index beyond its table, or a B-factor that is not finite.
    """
    for name, limit in (("element", n_elements), ("chain", n_chains),
                        ("residue_name", n_residue_names), ("entity", n_entities)):
        values = fields.get(name)
        if values is not None and len(values) and int(values.max()) >= limit:
            raise FileDefect(f"{name} index out of range")
    if "b_factor" in fields and not np.isfinite(fields["b_factor"]).all():
        raise FileDefect("b_factor not finite")


def check_displacement(values, error_mean):
    """
    Check the ``displacement`` section: every page's mean displacement at every level finite,
    not negative, 0 at level 0 (the atoms are their own spheres) and at most the level's mean
    error (which adds to each atom's displacement the difference of its radius and its
    sphere's): what Auto counts cannot say a level is farther from its atoms than it is.

    Parameters
    ----------
    values : ndarray, dtype=float32, shape=(n_pages, n_levels), Å
    error_mean : ndarray, dtype=float32, shape=(n_pages, n_levels), Å
        The page table's ``error_mean`` (checked by :func:`check_page_table`).

    Raises
    ------
    FileDefect
    """
    if not (np.isfinite(values).all() and (values >= 0).all()):
        raise FileDefect("a mean displacement is negative or not finite")
    if values.shape[1] and (values[:, 0] != 0).any():
        raise FileDefect("a mean displacement at level 0 is not 0")
    if (values > error_mean * (1 + 1e-5) + 1e-6).any():
        raise FileDefect("a mean displacement is larger than its level's mean error")


def check_instances(metadata, pages, instances, chains):
    """
    Check an instanced file's prototypes against its page table, and its instance table.

    Parameters
    ----------
    metadata : dict
        Checked by :func:`check_metadata` as version 2.
    pages : ndarray of :func:`~.lodfile.page_dtype`
        Checked by :func:`check_page_table`.
    instances : ndarray of :data:`~.lodfile.INSTANCE_DTYPE`, shape=(k,)
    chains : ndarray, dtype=uint32
        The ``instance_chains`` section.

    Raises
    ------
    FileDefect
        Prototypes that do not tile the pages in order or whose counts disagree with them,
        too many instances, an instance of no prototype, a transform that is not finite, not
        a rotation or moves beyond :data:`MAX_TRANSLATION`, or a chain beyond the file's.
    """
    prototypes = metadata["prototypes"]
    ranges = [p["pages"] for p in prototypes]
    if not ranges or any(len(r) != 2 for r in ranges):
        raise FileDefect("prototypes' page ranges are not pairs")
    ends = [0] + [end for _, end in ranges]
    if [first for first, _ in ranges] != ends[:-1] or ends[-1] != len(pages) or any(
            first >= end for first, end in ranges):
        raise FileDefect("prototypes do not cover the pages in order")
    atoms = pages["count"][:, 0].astype(np.int64)
    if [int(atoms[first:end].sum()) for first, end in ranges] != [p["atoms"] for p in prototypes]:
        raise FileDefect("prototype atoms do not add up to their pages' atoms")
    count = metadata["instances"]["count"]
    if not 1 <= count <= MAX_INSTANCES:
        raise FileDefect(f"{count} instances (a file has 1 to {MAX_INSTANCES})")
    which = instances["prototype"].astype(np.int64)
    if int(which.max()) >= len(prototypes):
        raise FileDefect("an instance of no prototype")
    per_prototype = np.bincount(which, minlength=len(prototypes))
    if per_prototype.tolist() != [p["instances"] for p in prototypes]:
        raise FileDefect("instances per prototype do not match the table")
    sizes = np.array([p["atoms"] for p in prototypes], np.int64)
    if int(sizes[which].sum()) != metadata["instances"]["atoms"]:
        raise FileDefect("instances.atoms is not the atoms of every instance")
    transform = instances["transform"]
    if not np.isfinite(transform).all():
        raise FileDefect("a transform is not finite")
    if rotation_deviation(transform[:, :, :3]).max() > ROTATION_TOLERANCE:
        raise FileDefect("a transform is not a rotation (singular, scaled or sheared)")
    if (np.linalg.det(transform[:, :, :3]) < 0).any():  # a mirror turns the structure's hand
        raise FileDefect("a transform mirrors (a rotation's determinant is 1, not -1)")
    if np.abs(transform[:, :, 3]).max() > MAX_TRANSLATION:
        raise FileDefect(f"a transform moves beyond {MAX_TRANSLATION:g} Å")
    if len(chains) and int(chains.max()) >= len(metadata["chain_names"]):
        raise FileDefect("instance chain index out of range")


def _conform(value, schema, where):
    """Raise :class:`FileDefect` unless `value` has `schema`'s shape. Recursion follows the
    schema, which is shallow, never the data."""
    if isinstance(schema, dict):
        if not isinstance(value, dict):
            raise FileDefect(f"{where} is not an object")
        for key, inner in schema.items():
            if key not in value:
                raise FileDefect(f"{where}.{key} is missing")
            _conform(value[key], inner, f"{where}.{key}")
    elif isinstance(schema, list):
        if not isinstance(value, list):
            raise FileDefect(f"{where} is not a list")
        for index, item in enumerate(value):
            _conform(item, schema[0], f"{where}[{index}]")
    else:
        kinds = schema if isinstance(schema, tuple) else (schema,)
        # JSON's true and false decode to bool, which Python counts as int
        if isinstance(value, bool) or not isinstance(value, kinds):
            raise FileDefect(f"{where} is not {_kind_name(kinds)}")
        if isinstance(value, float) and not math.isfinite(value):
            raise FileDefect(f"{where} is not finite")
        if isinstance(value, int) and not -_INT_LIMIT < value < _INT_LIMIT:
            raise FileDefect(f"{where} is out of range")


def _kind_name(kinds):
    names = {int: "an integer", float: "a number", str: "a string", type(None): "null"}
    return " or ".join(dict.fromkeys(names[kind] for kind in kinds))


def _as_json(value):
    """Tuples as lists, as a dtype description reads once through JSON."""
    if isinstance(value, (list, tuple)):
        return [_as_json(item) for item in value]
    return value
