"""
Building a ``.lod`` file: the one place that decides how.

A structure file is read whole and built in memory (:mod:`.inmemory`), an assembly as
instances of what its operators copy unless flattened; with a memory limit, the deposited
model of an mmCIF file is read in chunks and built out of core (:mod:`.outofcore`), into the
same file. Either clusters its pages in local processes or on Dask, as the options say
(:mod:`.clustering`). What every build shares is in :mod:`.lodparts`; what it is asked for is
one :class:`~.lodparts.BuildOptions`, whose fields the functions here take as keywords.
"""

from pathlib import Path

from . import outofcore
from .clustering import check_scheduler
from .errors import InputError
from .formats import format_from_name, structure_format
from .formats.cif_chunks import CIFChunks
from .inmemory import build_from_atoms, build_instanced
from .levels import DEFAULT_RADIUS_RULE
from .lodfile import checked_output
from .lodparts import DEFAULT_METHOD, BuildOptions, described_file
from .structure import ReadReport, joined_atoms, read_instances, read_structure

__all__ = ["DEFAULT_METHOD", "DEFAULT_RADIUS_RULE", "BuildOptions", "build_lod",
           "build_lod_from_atoms", "build_lod_from_chunks", "out_of_core_refusal"]


def build_lod(source, output, progress=None, **options):
    """
    Build the ``.lod`` file `output` from the structure file `source`.

    An assembly is stored as instances: what its operators copy once, and a transform per
    copy (``flatten`` stores every copy's atoms instead). With ``memory_limit``, the deposited
    model of an mmCIF file is read in chunks and built out of core, into the same file; any
    other build with a memory limit is refused (:func:`out_of_core_refusal`).

    Parameters
    ----------
    source, output : str or Path
    progress : callable, optional
        Called as ``progress(stage, done, total)`` while the build runs.
    **options
        The fields of :class:`~.lodparts.BuildOptions` (``assembly``, ``model``, ``jobs``,
        ``scheduler``, ``memory_limit``, ...).

    Returns
    -------
    dict
        The metadata written to the file.
    """
    options = BuildOptions(**options)
    source, output = Path(source), checked_output(output)
    if options.memory_limit is not None:
        structure_format(source)  # a missing or unknown file says so first
        refusal = out_of_core_refusal(source, options.assembly)
        if refusal is not None:
            raise InputError(f"{source}: {refusal}")
        return _build_out_of_core(source, output, options, progress)
    check_scheduler(options.scheduler)
    report = progress or (lambda stage, done, total: None)
    report("reading", 0, 1)
    if options.assembly is not None and not options.flatten:
        instances, read = read_instances(source, options.assembly, options.model,
                                         options.max_atoms, options.altloc)
        return build_instanced(instances, output, described_file(source), options, progress,
                               read)
    atoms, read = read_structure(source, options.assembly, options.model, options.max_atoms,
                                 options.altloc, return_report=True)
    return build_from_atoms(atoms, output, described_file(source), options, progress, read)


def _build_out_of_core(source, output, options, progress):
    """:func:`build_lod` with a memory limit: the deposited model of an mmCIF file, read in
    chunks (:class:`.formats.cif_chunks.CIFChunks`) and built out of core."""
    in_core_atoms = outofcore.in_core_atoms_for(options.memory_limit, options.jobs)
    report = progress or (lambda stage, done, total: None)
    report("reading", 0, 1)
    reader = CIFChunks(source, options.model, options.altloc, report)
    return outofcore.build_from_chunks(reader.chunks(), output, described_file(source),
                                       in_core_atoms, options, progress,
                                       lambda: ReadReport(reader.altlocs, ""),
                                       reader.table_order)


def out_of_core_refusal(source, assembly=None):
    """
    Why a build of `source` cannot be made out of core, or None where it can: only the
    deposited model of an mmCIF file is (``build --memory-limit`` reads no other format in
    chunks, and an assembly is stored as instances, which need little memory).

    Parameters
    ----------
    source : str or Path
        The structure file; its name alone decides (it need not be there yet).
    assembly : str, optional

    Returns
    -------
    str or None
        The reason, as a sentence to follow the file's name.
    """
    if assembly is not None:
        return ("--memory-limit builds the deposited model; an assembly is stored as "
                "instances, which need little memory: build it without --memory-limit")
    format = format_from_name(source)
    if format != "mmCIF":
        return (f"--memory-limit reads mmCIF files (.cif, .mmcif, optionally .gz) in chunks, "
                f"not {format}: convert it, or build without --memory-limit")
    return None


def build_lod_from_atoms(atoms, output, source, progress=None, **options):
    """
    Build a ``.lod`` file from :class:`.structure.Atoms` made by a script, in memory.

    `source` is the dict stored as the file's ``source`` metadata (``name``, and ``path``,
    ``sha256``, ... where the atoms come from a file). Other parameters as for
    :func:`build_lod`; ``memory_limit`` builds them out of core, as one chunk.
    """
    return build_lod_from_chunks([atoms], output, source, progress, **options)


def build_lod_from_chunks(chunks, output, source, progress=None, **options):
    """
    Build a ``.lod`` file from atoms that come in chunks (:class:`.structure.Atoms`, each with
    tables of its own: element symbols, chain names, ...; the same names in two chunks are
    one). In memory, the chunks are joined (:func:`.structure.joined_atoms`); with
    ``memory_limit``, they are built out of core a chunk at a time. The file is the same.

    Parameters as for :func:`build_lod_from_atoms`.
    """
    options = BuildOptions(**options)
    output = checked_output(output)
    if options.memory_limit is None:
        check_scheduler(options.scheduler)
        return build_from_atoms(joined_atoms(chunks), output, source, options, progress)
    return outofcore.build_from_chunks(
        chunks, output, source, outofcore.in_core_atoms_for(options.memory_limit, options.jobs),
        options, progress)
