"""
``python -m preprocess``: build, describe and check ``.lod`` files.

Errors are one line on stderr and a non-zero exit status, never a traceback; a failed build
leaves no output file.
"""

import argparse
import json
import os
import signal
import sys
import threading
import time
import warnings
from pathlib import Path

from .errors import InputError
from .formats import ALTLOC_POLICIES, MAX_ASSEMBLY_ATOMS

EXIT_ERROR = 2
EXIT_CORRUPT = 1


class _Parser(argparse.ArgumentParser):
    """argparse, but usage errors are one line too."""

    def error(self, message):
        raise InputError(f"{self.prog}: {message}")


class _Terminated(BaseException):
    """SIGTERM arrived: unwinds like Ctrl-C, so that what was being written is removed."""


def _terminate(signum, frame):
    raise _Terminated


#: Seconds after which a signal whose exception was lost is sent again (:func:`_send_again`).
SEND_AGAIN_SECONDS = 0.01


def _send_again(unraisable):
    """
    ``sys.unraisablehook``: an exception raised where it cannot propagate (in a finalizer, a
    ``__del__``) is reported and ignored, so a SIGTERM or Ctrl-C whose handler happened to
    run there would be lost, and the build would go on to its end (seen: a dead worker's
    process object collected as the signal came). The signal is sent again to the main
    thread, from a thread a moment later, when the main thread has left the finalizer and
    the exception stops the build as it should; any other unraisable exception is reported
    as Python reports it.
    """
    signum = {_Terminated: signal.SIGTERM,
              KeyboardInterrupt: signal.SIGINT}.get(unraisable.exc_type)
    if signum is None:
        sys.__unraisablehook__(unraisable)
        return
    again = threading.Timer(SEND_AGAIN_SECONDS, signal.pthread_kill,
                            (threading.main_thread().ident, signum))
    again.daemon = True
    again.start()


class _StreamLost(Exception):
    """A standard stream could not be written: its reader closed it (``| head``) or its
    disk is full. `error` is the OSError."""

    def __init__(self, stream, error):
        super().__init__(f"{stream}: {error.strerror or error}")
        self.error = error


class _Guarded:
    """A standard stream whose failures are :class:`_StreamLost`, which :func:`main` turns
    into an exit without a traceback: what cannot be written is lost, the work is not."""

    def __init__(self, stream, name):
        self._stream, self._name = stream, name

    def write(self, text):
        try:
            return self._stream.write(text)
        except OSError as error:
            raise _StreamLost(self._name, error) from None

    def flush(self):
        try:
            self._stream.flush()
        except OSError as error:
            raise _StreamLost(self._name, error) from None

    def __getattr__(self, name):
        return getattr(self._stream, name)


def main(argv=None):
    parser = _parser()
    warnings.showwarning = _show_warning
    signal.signal(signal.SIGTERM, _terminate)
    sys.unraisablehook = _send_again
    sys.stdout = _Guarded(sys.stdout, "standard output")
    try:
        args = parser.parse_args(argv)
        status = args.run(args)
        sys.stdout.flush()
        return status
    except _StreamLost as lost:
        return _lost(lost)
    except InputError as error:
        _say(f"molod: error: {error}")
        return EXIT_ERROR
    except KeyboardInterrupt:
        _say("molod: interrupted; nothing was written")
        return 130
    except _Terminated:
        _say("molod: terminated; nothing was written")
        return 128 + signal.SIGTERM


def _lost(lost):
    """The exit after standard output could not be written: quiet and 0 where its reader
    closed it (it has what it wanted; a .lod written stays), one line and
    :data:`EXIT_ERROR` where the output is lost (a full disk)."""
    # what is still buffered would fail again as Python exits: it goes nowhere instead
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.__stdout__.fileno())
    if isinstance(lost.error, BrokenPipeError):
        return 0
    _say(f"molod: error: cannot write the {lost}")
    return EXIT_ERROR


def _say(line):
    """`line` on stderr, unless stderr itself cannot be written (nothing more to say)."""
    try:
        print(line, file=sys.stderr, flush=True)
    except OSError:
        pass


def _parser():
    parser = _Parser(prog="python -m preprocess", description=(
        "Build and inspect molod .lod files (levels of detail of molecular structures)."))
    commands = parser.add_subparsers(required=True, metavar="COMMAND", parser_class=_Parser)

    build = commands.add_parser("build", help="build a .lod file from a structure file")
    build.add_argument("input", type=Path, help="PDB, mmCIF or BinaryCIF file, optionally .gz")
    build.add_argument("-o", "--output", type=Path,
                       help="output .lod (default: NAME[-assemblyID].lod in this directory)")
    _structure_arguments(build)
    build.add_argument("--max-atoms-per-page", type=int, default=32768, metavar="N",
                       help="split octree pages above N atoms (1..32768; default 32768)")
    build.add_argument("--method", default=None,
                       help="linkage: centroid, median, ward or single (default: centroid)")
    build.add_argument("--radius-rule", default=None, metavar="RULE",
                       help="a coarse point's radius: volume (R³ = Σr³; the default), eq3.2 "
                            "(the thesis: the mean of distance + radius) or area (R² = Σr²)")
    build.add_argument("--jobs", type=int, default=os.cpu_count() or 1, metavar="N",
                       help="worker processes for clustering, also those of --scheduler "
                            "local (default: all cores)")
    build.add_argument("--scheduler", metavar="ADDRESS",
                       help="cluster the pages on Dask: 'local' starts a LocalCluster of "
                            "--jobs workers, tcp://HOST:PORT uses a running dask scheduler "
                            "(same file, byte for byte; default: local processes, no Dask)")
    build.add_argument("--memory-limit", metavar="SIZE",
                       help="build out of core within SIZE of memory (e.g. 4GB), through "
                            "files beside the output; reads mmCIF (.cif) files in chunks "
                            "(same file, byte for byte; default: in memory)")
    build.add_argument("--flatten", action="store_true",
                       help="store every copy of --assembly as atoms of its own (default: "
                            "each distinct part once, and a transform per copy)")
    build.add_argument("--max-atoms", type=int, default=MAX_ASSEMBLY_ATOMS, metavar="N",
                       help="refuse assemblies that store more atoms (flattened: expand to; "
                            f"default {MAX_ASSEMBLY_ATOMS:,}: some 11 GB at the build's peak)")
    build.set_defaults(run=_build)

    demo = commands.add_parser("demo", help="build the embedded synthetic capsid (~1M atoms)")
    demo.add_argument("-o", "--output", type=Path, default=Path("demo.lod"))
    demo.add_argument("--jobs", type=int, default=os.cpu_count() or 1, metavar="N")
    demo.set_defaults(run=_demo)

    crowd = commands.add_parser("crowd", help="build a synthetic crowd of capsids, every "
                                "atom moved at random (~0.94 M atoms each), to test scale")
    crowd.add_argument("-o", "--output", type=Path, default=Path("crowd.lod"))
    crowd.add_argument("--capsids", type=int, default=8, metavar="N",
                       help="capsids in the crowd (default 8: 7.5 M atoms; 106: 10^8)")
    crowd.add_argument("--jobs", type=int, default=os.cpu_count() or 1, metavar="N")
    crowd.add_argument("--memory-limit", metavar="SIZE",
                       help="build out of core within SIZE of memory (default: in memory)")
    crowd.add_argument("--scheduler", metavar="ADDRESS", help="as for build")
    crowd.set_defaults(run=_crowd)

    info = commands.add_parser("info", help="levels, pages and parameters of a .lod file")
    info.add_argument("file", type=Path)
    info.add_argument("--json", action="store_true", help="print JSON")
    info.add_argument("--verify", action="store_true",
                      help="check every page: checksums, indices, spheres in their boxes")
    info.set_defaults(run=_info)

    inspect = commands.add_parser("inspect", help="describe a structure file without building")
    inspect.add_argument("input", type=Path)
    _structure_arguments(inspect)
    inspect.add_argument("--json", action="store_true", help="print JSON")
    inspect.set_defaults(run=_inspect)
    return parser


def _structure_arguments(parser):
    parser.add_argument("--assembly", metavar="ID", help="expand biological assembly ID")
    parser.add_argument("--model", type=int, default=1, help="model number (default: 1)")
    parser.add_argument("--altloc", choices=ALTLOC_POLICIES, default="first",
                        help="atoms at alternate locations: keep the first location of each "
                             "residue, the one of highest occupancy, or all as atoms of their "
                             "own (default: first)")


def _build(args):
    from .build import DEFAULT_METHOD, DEFAULT_RADIUS_RULE, build_lod
    from .names import default_output_name

    output = args.output or Path(default_output_name(args.input, args.assembly))
    if output.resolve() == args.input.resolve():
        raise InputError(f"{output}: the output would overwrite the input")
    started = time.perf_counter()
    metadata = build_lod(
        args.input, output, _Progress(), assembly=args.assembly, model=args.model,
        max_atoms_per_page=args.max_atoms_per_page, method=args.method or DEFAULT_METHOD,
        jobs=args.jobs, max_atoms=args.max_atoms, altloc=args.altloc,
        radius_rule=args.radius_rule or DEFAULT_RADIUS_RULE, scheduler=args.scheduler,
        flatten=args.flatten, memory_limit=_memory_limit(args),
    )
    return _built(output, metadata, started)


def _memory_limit(args):
    """Bytes of ``--memory-limit``, or None."""
    from .memory import parse_memory_limit

    return None if args.memory_limit is None else parse_memory_limit(args.memory_limit)


def _crowd(args):
    from .build import build_lod_from_chunks
    from .synthetic import crowd_description, synthetic_crowd

    if args.capsids < 1:
        raise InputError(f"--capsids must be at least 1 (got {args.capsids})")
    description = crowd_description(args.capsids)
    _say(f"molod crowd: {description}")
    source = {"name": "synthetic crowd", "path": None, "sha256": None,
              "description": description}
    started, progress = time.perf_counter(), _Progress()

    def capsids():
        for done, capsid in enumerate(synthetic_crowd(args.capsids)):
            progress("reading", done, args.capsids)
            yield capsid

    metadata = build_lod_from_chunks(capsids(), args.output, source, progress, jobs=args.jobs,
                                     scheduler=args.scheduler, memory_limit=_memory_limit(args))
    return _built(args.output, metadata, started)


def _demo(args):
    from .build import DEFAULT_METHOD, build_lod_from_atoms
    from .synthetic import DESCRIPTION, synthetic_capsid

    _say(f"molod demo: {DESCRIPTION}")
    started = time.perf_counter()
    atoms = synthetic_capsid()
    source = {"name": "synthetic capsid", "path": None, "sha256": None,
              "description": DESCRIPTION}
    metadata = build_lod_from_atoms(atoms, args.output, source, _Progress(),
                                    method=DEFAULT_METHOD, jobs=args.jobs)
    return _built(args.output, metadata, started)


def _built(output, metadata, started):
    _say(f"wrote {output} ({os.path.getsize(output) / 1e6:.1f} MB) in "
         f"{time.perf_counter() - started:.1f} s")
    print(level_table(metadata))
    return 0


def _info(args):
    from .lodfile import LodFile

    lod = LodFile(args.file)
    problems = lod.verify() if args.verify else []
    summary = info_summary(lod)
    if args.verify:
        summary["verified"] = not problems
        summary["problems"] = problems
    if args.json:  # strict JSON: opening refused any file whose numbers are not finite
        print(json.dumps(summary, indent=2, allow_nan=False))
    else:
        print(level_table(lod.metadata, title=str(args.file)))
        if args.verify:
            print("verified: every page intact (checksums, indices, spheres in their boxes)"
                  if not problems else f"verified: {len(problems)} corrupt page levels")
    for problem in problems:
        _say(f"molod: error: {problem}")
    return EXIT_CORRUPT if problems else 0


def info_summary(lod):
    """The stable JSON of ``info``: ``levels`` (level 0 first) and ``pages`` among others."""
    meta = lod.metadata
    return {
        "file": str(lod.path),
        "format_version": meta["version"],
        "source": meta["source"],
        "assembly": meta["assembly"],
        "model": meta["model"],
        "altloc": meta.get("altloc"),  # absent from files built before it was counted
        # files built before the choice have no radius_rule: they used eq. 3.2
        "parameters": {**meta["parameters"], "radius_rule": radius_rule_name(meta["parameters"])},
        "atoms": meta["atoms"],
        "pages": meta["pages"],
        "levels": meta["levels"],
        "bounds": meta["bounds"],
        "chains": len(meta["chain_names"]),
        # version 2: the instances' count and atoms (every copy's), and each prototype's
        "instances": meta.get("instances"),
        "prototypes": [{key: p[key] for key in ("atoms", "chains", "instances")}
                       for p in meta.get("prototypes", ())] or None,
    }


def level_table(metadata, title=None):
    """Points per level and their error, as thesis Table 6.1 (plain text)."""
    params = metadata["parameters"]
    source = metadata["source"].get("name", "")
    assembly = f" assembly {metadata['assembly']}" if metadata["assembly"] else ""
    lines = [
        f"{title or 'built'}: {source}{assembly}, {metadata['atoms']:,} atoms, "
        f"{metadata['pages']:,} pages of <= {params['max_atoms_per_page']:,} atoms, "
        f"{params['method']} linkage, {radius_rule_name(params)} radii",
        *instance_lines(metadata),
        *altloc_lines(metadata.get("altloc"), metadata["model"], metadata["assembly"]),
        f"{'level':>5}  {'cut (Å)':>8}  {'points':>12}  {'% atoms':>8}  "
        f"{'err max (Å)':>11}  {'err mean (Å)':>12}",
    ]
    for level in metadata["levels"]:
        cutoff = "atoms" if level["level"] == 0 else (
            "page" if level["cutoff"] is None else f"{level['cutoff']:g}")
        lines.append(
            f"{level['level']:>5}  {cutoff:>8}  {level['points']:>12,}  "
            f"{100 * level['points'] / metadata['atoms']:>8.2f}  "
            f"{level['error_max']:>11.2f}  {level['error_mean']:>12.2f}")
    return "\n".join(lines)


#: What each ``--altloc`` policy kept, for :func:`altloc_lines`.
_KEPT = {"first": "kept the first location in each residue",
         "occupancy": "kept the location of highest occupancy in each residue",
         "all": "kept every location as an atom of its own"}


def instance_lines(metadata):
    """What an instanced file's atoms are copies of, as one line (none for a flattened
    file)."""
    instances = metadata.get("instances")
    if instances is None:
        return []
    prototypes = metadata["prototypes"]
    # an ensemble's prototypes are its ingredients, each with its own copies
    sizes = ", ".join(f"{p['ingredient']} {p['instances']:,} × {p['atoms']:,} atoms"
                      if "ingredient" in p else f"{p['atoms']:,} atoms" for p in prototypes)
    kind = "ingredient" if "ingredient" in prototypes[0] else "part"
    return [f"instanced: {instances['count']:,} copies of {len(prototypes)} "
            f"{kind}{'s' if len(prototypes) > 1 else ''} ({sizes}): "
            f"{instances['atoms']:,} atoms in the scene"]


def radius_rule_name(parameters):
    """The radius rule of a file's ``parameters``; files built before there was a choice
    (molod preprocess < 0.3) have none and used thesis eq. 3.2."""
    return parameters.get("radius_rule", "eq3.2")


def altloc_lines(altloc, model, assembly):
    """
    What the alternate-location policy did, as one line; none when the model has no
    alternate locations (or `altloc`, from a file built before they were counted, is None).
    The counts are the model's, before an assembly copies it, and the line says so:
    ``alternate locations in model 1: 12 atoms; kept the first location in each residue
    (--altloc first), left out 6``.
    """
    if not altloc or not altloc["atoms_with_altloc"]:
        return []
    scope = f"model {model}" + (" (before the assembly copies it)" if assembly else "")
    left_out = "" if altloc["policy"] == "all" else f", left out {altloc['left_out']:,}"
    return [f"alternate locations in {scope}: {altloc['atoms_with_altloc']:,} atoms; "
            f"{_KEPT[altloc['policy']]} (--altloc {altloc['policy']}){left_out}"]


def _inspect(args):
    from .structure import inspect_structure

    summary = inspect_structure(args.input, args.assembly, args.model, args.altloc)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    chosen = f"assembly {args.assembly}" if args.assembly else f"model {args.model}"
    lo, hi = summary["bounds"]["min"], summary["bounds"]["max"]
    print(f"{summary['file']}: {summary['format']}, {summary['models']} model(s)")
    print(f"{chosen}: {summary['atoms']:,} atoms, {summary['chains']:,} chains, bounds "
          f"({lo[0]:.1f}, {lo[1]:.1f}, {lo[2]:.1f}) .. ({hi[0]:.1f}, {hi[1]:.1f}, {hi[2]:.1f}) Å")
    print("elements: " + ", ".join(f"{s} {n:,}" for s, n in summary["elements"].items()))
    for line in altloc_lines(summary["altloc"], args.model, args.assembly):
        print(line)
    for assembly in summary["assemblies"]:
        print(f"assembly {assembly['id']}: {assembly['operators']} operators, "
              f"{assembly['atoms']:,} atoms  {assembly['name']}")
        print("  " + reading_line(assembly))
        for ingredient in assembly["ingredients"] or ():
            print(f"  ingredient {ingredient['name']} (model {ingredient['model']}): "
                  f"{ingredient['copies']:,} copies of {ingredient['atoms']:,} atoms")
    return 0


def reading_line(assembly):
    """How an assembly of ``inspect`` was read, as words: ``rows copy chains of the model
    by label_asym_id``, or, for an ensemble, ``an ensemble of 8 ingredients: each row
    copies chains of the model its PDB_model_num names, by auth_asym_id``."""
    reading = assembly["reading"]
    if reading["models"] is None:
        return f"rows copy chains of the model read, by {reading['chains']}"
    return (f"an ensemble of {len(assembly['ingredients']):,} ingredients: each row copies "
            f"chains of the model its {reading['models']} names, by {reading['chains']}")


class _Progress:
    """Progress on stderr: one updating line on a terminal, a few lines otherwise."""

    def __init__(self):
        self.tty = sys.stderr.isatty()
        self.stage = None
        self.last_tenth = -1

    def __call__(self, stage, done, total):
        if self.tty:
            end = "\n" if done == total else ""
            self._print(f"\r{stage}: {done}/{total}", end)
            return
        tenth = 10 * done // max(total, 1)
        if stage != self.stage or tenth != self.last_tenth:
            self._print(f"{stage}: {done}/{total}", "\n")
        self.stage, self.last_tenth = stage, tenth

    def _print(self, text, end):
        # a closed stderr (2>&1 | head) stops the progress, not the build
        try:
            print(text, end=end, file=sys.stderr, flush=True)
        except OSError:
            pass


def _show_warning(message, category, filename, lineno, file=None, line=None):
    _say(f"molod: warning: {message}")
