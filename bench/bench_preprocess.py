"""
Benchmark of preprocessing: build time and peak memory, the cost of opening a ``.lod``, a
table of the clustering methods (build time, points per level, geometric error), and the
build on Dask against local processes with the scaling model it gives, and the out-of-core
build of a synthetic non-repetitive crowd of 10^8 atoms against the in-memory one.

Writes CSV files and PNG charts to ``--out``. Run with ``make bench-preprocess``. The machine
is shared and noisy: each figure is the median of ``--repeats`` runs made in this one run.
Assemblies are built ``--flatten`` (every copy as atoms of its own), as they were before
instanced builds became the default, so the figures measure the atoms of the assembly.
"""

import argparse
import csv
import hashlib
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import psutil

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
sys.path.insert(0, str(ROOT))

from preprocess.levels import METHODS, page_levels  # noqa: E402
from preprocess.lodfile import LodFile  # noqa: E402
from preprocess.octree import build_pages  # noqa: E402
from preprocess.pointcode import unpack_points  # noqa: E402
from preprocess.structure import read_structure  # noqa: E402

DATA_SETS = [("1sva", "1sva.cif.gz", "1"), ("1M4X", "1M4X.cif", "1")]
PARTS = ("speed", "methods", "blocks", "dask", "outofcore", "reading")
#: The out-of-core runs: (capsids of the synthetic crowd, --memory-limit or None for the
#: in-memory build); 106 capsids are 1.0e8 atoms.
OUT_OF_CORE_RUNS = ((8, None), (8, "1GB"), (106, "2GB"))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--repeats", type=int, default=3, help="runs per 1sva figure")
    parser.add_argument("--skip-large", action="store_true", help="leave out 1M4X (16M atoms)")
    parser.add_argument("--only", action="append", choices=PARTS,
                        help="run only this part (repeatable; default: all)")
    args = parser.parse_args()
    parts = args.only or PARTS
    args.out.mkdir(parents=True, exist_ok=True)
    for name in ("1sva.cif.gz", "1M4X.cif"):
        if not (DATA / name).is_file():
            sys.exit(f"bench: {DATA / name} is missing")
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        if "speed" in parts:
            speed = bench_builds(scratch, args.repeats, args.skip_large)
            write_csv(args.out / "preprocess_speed.csv", speed)
        if "methods" in parts:
            methods = bench_methods(scratch)
            write_csv(args.out / "preprocess_methods.csv", methods)
            chart(methods, args.out / "preprocess_methods.png")
        if "blocks" in parts:
            write_csv(args.out / "preprocess_blocks.csv", bench_blocks())
        if "dask" in parts:
            dask_rows = bench_dask(scratch, args.repeats, args.skip_large)
            write_csv(args.out / "preprocess_dask.csv", dask_rows)
            scaling = scaling_model(dask_rows)
            write_csv(args.out / "preprocess_dask_scaling.csv", scaling)
            chart_dask(dask_rows, scaling, args.out / "preprocess_dask.png")
        if "outofcore" in parts:
            out_of_core = bench_out_of_core(scratch)
            write_csv(args.out / "preprocess_outofcore.csv", out_of_core)
            chart_out_of_core(out_of_core, args.out / "preprocess_outofcore.png")
        if "reading" in parts:
            write_csv(args.out / "preprocess_reading.csv", bench_reading(args.repeats))
    print(f"bench: results in {args.out}")


def bench_builds(scratch, repeats, skip_large):
    """Wall time and peak memory of ``python -m preprocess build --jobs 2``, and the cost of
    opening the result in a fresh process."""
    rows = []
    for name, file, assembly in DATA_SETS:
        if skip_large and name == "1M4X":
            continue
        output = scratch / f"{name}.lod"
        runs = [measure([sys.executable, "-m", "preprocess", "build", DATA / file,
                         "--assembly", assembly, "--flatten", "-o", output, "--jobs", "2"])
                for _ in range(repeats if name == "1sva" else 1)]
        opens = [measure([sys.executable, "-c", OPEN_SNIPPET, output]) for _ in range(5)]
        opened = [json.loads(o["stdout"]) for o in opens]
        row = {
            "data_set": name, "atoms": LodFile(output).metadata["atoms"], "runs": len(runs),
            "build_s_median": statistics.median(r["wall_s"] for r in runs),
            "build_peak_rss_main_mb": max(r["peak_rss_main_mb"] for r in runs),
            "build_peak_pss_tree_mb": max(r["peak_pss_tree_mb"] for r in runs),
            "lod_mb": output.stat().st_size / 1e6,
            "open_s_median": statistics.median(o["open_s"] for o in opened),
            "open_rss_mb_median": statistics.median(o["rss_mb"] for o in opened),
        }
        print(f"bench: {row}", file=sys.stderr)
        rows.append(row)
    return rows


# Opening a .lod in a fresh interpreter: time of LodFile() and the resident memory after it
# and after reading one page's level 0.
OPEN_SNIPPET = """
import json, sys, time, psutil
sys.path.insert(0, %r)
from preprocess.lodfile import LodFile
start = time.perf_counter()
lod = LodFile(sys.argv[1])
lod.points(len(lod) // 2, 0)
elapsed = time.perf_counter() - start
print(json.dumps({"open_s": elapsed, "rss_mb": psutil.Process().memory_info().rss / 1e6}))
""" % str(ROOT)


def measure(command):
    """Run `command`, polling the memory of its process tree; wall time in s, memory in MB."""
    started = time.perf_counter()
    process = psutil.Popen([str(c) for c in command], cwd=ROOT, stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL, text=True)
    peak_main = peak_tree = 0
    while process.poll() is None:
        try:
            tree = [process] + process.children(recursive=True)
            peak_main = max(peak_main, process.memory_info().rss)
            peak_tree = max(peak_tree, sum(p.memory_full_info().pss for p in tree))
        except psutil.Error:
            pass
        time.sleep(0.1)
    wall = time.perf_counter() - started
    stdout = process.stdout.read()
    if process.returncode != 0:
        sys.exit(f"bench: {' '.join(map(str, command))} failed")
    return {"wall_s": wall, "peak_rss_main_mb": peak_main / 1e6,
            "peak_pss_tree_mb": peak_tree / 1e6, "stdout": stdout}


def bench_methods(scratch):
    """Each linkage on 1sva assembly 1: build time, points per level, the Hausdorff bound
    recorded in the file, and the volume IoU of each level's spheres against the atoms on
    three pages (smallest, median and largest)."""
    rows = []
    for method in METHODS:
        output = scratch / f"1sva-{method}.lod"
        run = measure([sys.executable, "-m", "preprocess", "build", DATA / "1sva.cif.gz",
                       "--assembly", "1", "--flatten", "-o", output, "--jobs", "2",
                       "--method", method])
        lod = LodFile(output)
        sizes = lod.pages["count"][:, 0]
        chosen = np.argsort(sizes)[[0, len(sizes) // 2, -1]]
        for level in lod.metadata["levels"]:
            iou = [volume_iou(lod, int(page), level["level"]) for page in chosen]
            rows.append({
                "method": method, "build_s": run["wall_s"], "level": level["level"],
                "cutoff_A": level["cutoff"], "points": level["points"],
                "points_fraction": level["points"] / lod.metadata["atoms"],
                "hausdorff_bound_max_A": level["error_max"],
                "displacement_mean_A": level["error_mean"],
                "volume_iou_mean": float(np.mean(iou)),
            })
        print(f"bench: {method}: {run['wall_s']:.1f} s", file=sys.stderr)
    return rows


def bench_blocks():
    """Clustering the finest level in 4096-atom blocks versus over the whole page: time and
    level-1 points on the three largest pages of 1sva (centroid linkage)."""
    atoms = read_structure(DATA / "1sva.cif.gz", "1")
    order, starts, _ = build_pages(atoms.position)
    largest = np.argsort(np.diff(starts))[-3:]
    rows = []
    for page in largest:
        index = order[starts[page]:starts[page + 1]]
        for block_atoms in (4096, 32768):
            times = []
            for _ in range(3):
                started = time.perf_counter()
                levels = page_levels(atoms.position[index], atoms.radius[index],
                                     "centroid", block_atoms=block_atoms)
                times.append(time.perf_counter() - started)
            rows.append({
                "page_atoms": len(index), "block_atoms": block_atoms,
                "seconds_median": statistics.median(times),
                **{f"level{l}_points": len(levels[l].position) for l in (1, 2, 3)},
                **{f"level{l}_error_mean_A": levels[l].error_mean for l in (1, 2, 3)},
            })
    return rows


def volume_iou(lod, page, level, max_voxels=4_000_000):
    """Intersection over union of the volume of a page's level and of its atoms, rasterised
    on a grid over the page box (voxel 0.75 Å, coarser where the box is large)."""
    low, high = lod.pages["box_min"][page].astype(float), lod.pages["box_max"][page].astype(float)
    voxel = max(0.75, float(np.prod(high - low) / max_voxels) ** (1 / 3))
    shape = np.ceil((high - low) / voxel).astype(int) + 1
    atoms = rasterise(*unpack_points(lod.points(page, 0))[:2], low, voxel, shape)
    spheres = rasterise(*unpack_points(lod.points(page, level))[:2], low, voxel, shape)
    return (atoms & spheres).sum() / max((atoms | spheres).sum(), 1)


def rasterise(centre, radius, low, voxel, shape):
    grid = np.zeros(shape, bool)
    axes = [low[k] + voxel * np.arange(shape[k]) for k in range(3)]
    for c, r in zip(centre.astype(float), radius.astype(float)):
        lo = np.maximum(np.floor((c - r - low) / voxel).astype(int), 0)
        hi = np.minimum(np.ceil((c + r - low) / voxel).astype(int) + 1, shape)
        x, y, z = (axes[k][lo[k]:hi[k]] - c[k] for k in range(3))
        inside = x[:, None, None] ** 2 + y[None, :, None] ** 2 + z[None, None, :] ** 2 <= r * r
        grid[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] |= inside
    return grid


# ---------------------------------------------------------------------------------------------
# The build on Dask against local processes, and the scaling model

#: Workers in both modes: ``--jobs 2`` local processes, and a cluster of 2 single-threaded
#: Dask workers.
WORKERS = 2
#: The structure size the scaling model is stated for (atoms).
TARGET_ATOMS = 10**9
#: Cluster sizes the model is tabulated for.
MODEL_WORKERS = (1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024)
_PROGRESS = re.compile(r"^(?P<stage>[a-z ]+): (?P<done>\d+)/(?P<total>\d+)$")
#: The client's stages, as ``preprocess build`` reports them on stderr.
STAGE_LINES = ("reading", "dividing into pages", "clustering pages", "writing", "done")


def bench_dask(scratch, repeats, skip_large):
    """
    ``build --flatten --jobs 2`` of each data set in local processes and on a Dask cluster of
    2 workers: wall time, the client's stages (s), and the peak memory (MB) of the client, of
    the scheduler and of each worker; medians over `repeats` runs (one of 1M4X).

    The cluster is started for each run as a user starts one (``dask scheduler``,
    ``dask worker --nworkers 2 --nthreads 1``: what ``LocalCluster(n_workers=2,
    threads_per_worker=1)`` starts, with the scheduler in a process of its own so that its
    memory shows), and the build is sent to it with ``--scheduler tcp://...``. A worker's
    peak is its own ``getrusage`` maximum RSS (Dask workers) or the largest RSS seen in 0.1 s
    polls (forked local workers, whose RSS counts the atoms they share with the client; their
    unique memory, USS, is given too). Dividing into pages is timed on its own, in this
    process, on the same atoms (the build reports no line between it and clustering).
    """
    rows = []
    for name, file, assembly in DATA_SETS:
        if skip_large and name == "1M4X":
            continue
        runs = repeats if name == "1sva" else 1
        dividing = time_dividing(DATA / file, assembly, runs)
        digests = {}
        for mode in ("processes", "dask"):
            output = scratch / f"{name}-{mode}.lod"
            command = [sys.executable, "-m", "preprocess", "build", DATA / file, "--assembly",
                       assembly, "--flatten", "-o", output, "--jobs", str(WORKERS)]
            results = []
            for _ in range(runs):
                if mode == "processes":
                    results.append(measure_build(command))
                else:
                    with dask_cluster(scratch, WORKERS) as cluster:
                        results.append(measure_build(
                            command + ["--scheduler", cluster["address"]], cluster))
            digests[mode] = hashlib.sha256(output.read_bytes()).hexdigest()
            rows.append(dask_row(name, mode, LodFile(output).metadata, results, dividing))
            print(f"bench: {rows[-1]}", file=sys.stderr)
        for row in rows[-2:]:
            row["same_file"] = digests["processes"] == digests["dask"]
    return rows


def bench_out_of_core(scratch):
    """
    ``crowd`` (the synthetic non-repetitive crowd of capsids) built in memory and out of core
    (``--memory-limit``), ``--jobs 2``, one run each (:data:`OUT_OF_CORE_RUNS`): wall time,
    the client's stages, the peak memory of the client and of the whole build (the client's
    RSS and its workers' unique memory, USS, summed in each poll: what the limit bounds), and
    whether the in-memory and out-of-core files of one crowd are the same.
    """
    rows, digests = [], {}
    for capsids, limit in OUT_OF_CORE_RUNS:
        output = scratch / f"crowd-{capsids}-{limit or 'memory'}.lod"
        command = [sys.executable, "-m", "preprocess", "crowd", "--capsids", str(capsids),
                   "-o", output, "--jobs", str(WORKERS)]
        result = measure_build(command + (["--memory-limit", limit] if limit else []))
        metadata = LodFile(output).metadata
        digests[capsids, limit] = hashlib.sha256(output.read_bytes()).hexdigest()
        same = [digest == digests[capsids, limit] for (c, other), digest in digests.items()
                if c == capsids and other != limit]
        rows.append({
            "data_set": f"crowd of {capsids}", "atoms": metadata["atoms"],
            "pages": metadata["pages"], "mode": "out of core" if limit else "in memory",
            "memory_limit": limit or "", "workers": WORKERS, "wall_s": result["wall_s"],
            **{f"{stage}_s": seconds for stage, seconds in result["stages"].items()},
            "client_peak_rss_mb": result["client_rss"] / 1e6,
            "client_peak_uss_mb": result["client_uss"] / 1e6,
            "build_peak_mb": result["tree_peak"] / 1e6,
            "build_bytes_per_atom": result["tree_peak"] / metadata["atoms"],
            "worker_peak_uss_mb": " ".join(f"{v / 1e6:.0f}" for v in result["worker_uss"]),
            "lod_mb": output.stat().st_size / 1e6,
            "same_file_as_other_mode": same[0] if same else None,
            "note": f"one run; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} "
                    "cores at its end",
        })
        print(f"bench: {rows[-1]}", file=sys.stderr)
        if capsids > 8:
            output.unlink()  # 3 GB
    return rows


#: mmCIF files whose reading is timed: the largest deposited model of ../shared/data, plain
#: and gzip-compressed (1M4X: one asymmetric unit).
READING_FILES = ("4v5a.cif.gz", "1M4X.cif")


def bench_reading(repeats):
    """Seconds (median of `repeats`) and µs per atom of reading the deposited model of each
    of :data:`READING_FILES` whole through biotite (:func:`read_structure`, the in-memory
    build's reader) and in chunks (:class:`CIFChunks`, ``--memory-limit``'s), in this
    process; the two give the same atoms (tested)."""
    import warnings

    from preprocess.formats.cif_chunks import CIFChunks

    rows = []
    for name in READING_FILES:
        for reader in ("biotite, whole file", "chunks"):
            times = []
            for _ in range(repeats):
                started = time.perf_counter()
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    if reader == "chunks":
                        atoms = sum(len(c) for c in CIFChunks(DATA / name).chunks())
                    else:
                        atoms = len(read_structure(DATA / name))
                times.append(time.perf_counter() - started)
            rows.append({"file": name, "reader": reader, "atoms": atoms,
                         "seconds_median": statistics.median(times),
                         "us_per_atom": statistics.median(times) / atoms * 1e6,
                         "runs": repeats,
                         "note": f"load average {os.getloadavg()[0]:.1f} on "
                                 f"{os.cpu_count()} cores at its end"})
            print(f"bench: {rows[-1]}", file=sys.stderr)
    return rows


def chart_out_of_core(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (ax_memory, ax_time) = plt.subplots(1, 2, figsize=(12, 4.5))
    labels = [f"{r['atoms'] / 1e6:.1f} M atoms\n{r['mode']}"
              + (f" ({r['memory_limit']})" if r["memory_limit"] else "") for r in rows]
    x = np.arange(len(rows))
    ax_memory.bar(x - 0.2, [r["build_peak_mb"] for r in rows], 0.4,
                  label="build (client RSS + workers' USS)")
    ax_memory.bar(x + 0.2, [r["client_peak_rss_mb"] for r in rows], 0.4, label="client RSS")
    in_memory = [r for r in rows if not r["memory_limit"]]
    for index, row in enumerate(rows):
        if row["memory_limit"]:
            limit = float(row["memory_limit"].removesuffix("GB")) * 1e3
            ax_memory.hlines(limit, index - 0.45, index + 0.45, colors="k", linestyles=":")
            if in_memory and row["atoms"] > in_memory[0]["atoms"]:
                # what the in-memory build would hold, at its measured bytes per atom
                estimate = in_memory[0]["build_bytes_per_atom"] * row["atoms"] / 1e6
                ax_memory.text(index, limit * 1.04, f"in memory: ~{estimate / 1e3:.1f} GB\n"
                               f"({in_memory[0]['build_bytes_per_atom']:.0f} B/atom, "
                               "extrapolated)", ha="center", fontsize=8)
    top = max([r["build_peak_mb"] for r in rows]
              + [float(r["memory_limit"].removesuffix("GB")) * 1e3 for r in rows
                 if r["memory_limit"]])
    ax_memory.set(xticks=x, xticklabels=labels, ylabel="peak memory (MB)", ylim=(0, top * 1.3),
                  title="peak memory (dotted: --memory-limit)")
    ax_memory.legend(fontsize=8, loc="upper left")
    stages = ("reading_s", "dividing_s", "clustering_s", "writing_s")
    bottom = np.zeros(len(rows))
    for stage in stages:
        values = np.array([r[stage] / 60 for r in rows])
        ax_time.bar(x, values, bottom=bottom, label=stage.removesuffix("_s"))
        bottom += values
    ax_time.set(xticks=x, xticklabels=labels, ylabel="minutes",
                title=f"wall time by stage, {WORKERS} workers")
    ax_time.legend(fontsize=8)
    for axis in (ax_memory, ax_time):
        axis.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    print(f"bench: wrote {path}", file=sys.stderr)


def time_dividing(path, assembly, runs):
    """Seconds (median of `runs`) of dividing the flattened atoms of `assembly` into pages as
    the build does: the octree order, then the atoms taken in it."""
    atoms = read_structure(path, assembly)
    times = []
    for _ in range(runs):
        started = time.perf_counter()
        order, _, _ = build_pages(atoms.position)
        atoms.take(order)
        times.append(time.perf_counter() - started)
    return statistics.median(times)


@contextmanager
def dask_cluster(scratch, workers):
    """A Dask cluster on this machine, as ``dask scheduler`` and ``dask worker`` start one,
    with ``preprocess`` importable; yields its ``address``, a ``client`` of the bench, the
    scheduler's process and the workers' process ids. Closed at the end, whatever ends it."""
    from distributed import Client

    scheduler_file = scratch / "scheduler.json"
    scheduler_file.unlink(missing_ok=True)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    quiet = {"cwd": ROOT, "env": env, "stdout": subprocess.DEVNULL,
             "stderr": subprocess.DEVNULL}
    processes = [psutil.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                               "--scheduler-file", str(scheduler_file), "--port", "0",
                               # its HTTP server runs even without a dashboard: not on
                               # Dask's default port, which another cluster may want
                               "--no-dashboard", "--dashboard-address", ":0"], **quiet)]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.is_file():
            if time.monotonic() > deadline or processes[0].poll() is not None:
                sys.exit("bench: the dask scheduler did not start")
            time.sleep(0.1)
        processes.append(psutil.Popen([sys.executable, "-m", "distributed.cli.dask_worker",
                                       "--scheduler-file", str(scheduler_file), "--nworkers",
                                       str(workers), "--nthreads", "1", "--no-dashboard"],
                                      **quiet))
        with Client(scheduler_file=str(scheduler_file), set_as_default=False) as client:
            client.wait_for_workers(workers, timeout=120)
            yield {"address": client.scheduler.address, "client": client,
                   "scheduler": processes[0],
                   "worker_pids": sorted(client.run(os.getpid).values()),
                   "cpu_before": _cpu_seconds(client)}
    finally:
        for process in reversed(processes):
            process.terminate()
            try:
                process.wait(30)
            except psutil.TimeoutExpired:
                process.kill()


def _cpu_seconds(client):
    """CPU seconds (user + system) each Dask worker of `client` has used, by address."""
    usage = client.run(resource.getrusage, resource.RUSAGE_SELF)
    return {address: u.ru_utime + u.ru_stime for address, u in usage.items()}


def measure_build(command, cluster=None):
    """
    Run one build, polling every 0.1 s the memory of the client (the build's process), of
    its workers (its children, or the Dask workers of `cluster`) and of the scheduler, and
    timing the stage lines it prints.

    Returns
    -------
    dict
        ``wall_s``; ``stages``: seconds from each stage line to the next (``startup`` is
        from the start to the first line, ``exit`` from ``done`` to the end);
        ``client_rss``, ``client_uss``, ``scheduler_rss``: peaks in bytes (0 without a
        scheduler); ``worker_rss``, ``worker_uss``: each worker's peak, in bytes;
        ``worker_cpu_s``: the CPU seconds all workers spent in this build; ``tree_peak``:
        the largest sum, in one poll, of the client's RSS and its forked workers' USS.
    """
    lines = []
    started = time.perf_counter()
    process = psutil.Popen([str(c) for c in command], cwd=ROOT, stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True)
    reader = threading.Thread(target=lambda: lines.extend(
        (time.perf_counter(), line.rstrip("\n")) for line in process.stderr), daemon=True)
    reader.start()
    peak = {}  # (role, pid) -> [rss, uss, cpu seconds]

    def sample(role, proc):
        try:
            memory, cpu = proc.memory_full_info(), proc.cpu_times()
        except psutil.Error:  # gone between listing and reading
            return
        kept = peak.setdefault((role, proc.pid), [0, 0, 0.0])
        kept[0], kept[1] = max(kept[0], memory.rss), max(kept[1], memory.uss)
        kept[2] = max(kept[2], cpu.user + cpu.system)

    workers = [psutil.Process(pid) for pid in cluster["worker_pids"]] if cluster else []
    tree_peak = 0  # the client's RSS and its own workers' USS, summed in one poll
    while process.poll() is None:
        sample("client", process)
        try:
            children = workers or process.children(recursive=True)
        except psutil.Error:
            children = []
        for child in children:
            sample("worker", child)
        try:
            tree_peak = max(tree_peak, process.memory_info().rss + sum(
                child.memory_full_info().uss for child in children if not workers))
        except psutil.Error:
            pass
        if cluster:
            sample("scheduler", cluster["scheduler"])
        time.sleep(0.1)
    ended = time.perf_counter()
    reader.join()
    if process.returncode != 0:
        sys.exit(f"bench: {' '.join(map(str, command))} failed: "
                 f"{lines[-1][1] if lines else 'no output'}")
    worker_rss = sorted((kept[0] for (role, _), kept in peak.items() if role == "worker"),
                        reverse=True)
    # forked workers: their CPU time at the last poll (they start when clustering does)
    worker_cpu = sum(kept[2] for (role, _), kept in peak.items() if role == "worker")
    if cluster:  # each Dask worker's exact peak and CPU time, from the kernel
        usage = cluster["client"].run(resource.getrusage, resource.RUSAGE_SELF)
        worker_rss = sorted((u.ru_maxrss * 1024 for u in usage.values()), reverse=True)
        worker_cpu = sum(u.ru_utime + u.ru_stime - cluster["cpu_before"][address]
                         for address, u in usage.items())
    return {
        "wall_s": ended - started, "stages": stage_seconds(lines, started, ended),
        "client_rss": peak[("client", process.pid)][0],
        "client_uss": peak[("client", process.pid)][1],
        "scheduler_rss": max([k[0] for (r, _), k in peak.items() if r == "scheduler"] or [0]),
        "worker_rss": worker_rss, "worker_cpu_s": worker_cpu, "tree_peak": tree_peak,
        "worker_uss": sorted((k[1] for (r, _), k in peak.items() if r == "worker"),
                             reverse=True),
    }


def stage_seconds(lines, started, ended):
    """Seconds of each client stage from the times its first progress line arrived:
    {"startup", "reading", "dividing+clustering", "dividing", "clustering", "writing",
    "exit"}."""
    first = {}
    for at, line in lines:
        match = _PROGRESS.match(line)
        if match:
            first.setdefault(match["stage"], at)
    missing = [stage for stage in STAGE_LINES if stage not in first]
    if missing:
        sys.exit(f"bench: the build printed no '{missing[0]}' line")
    return {"startup": first["reading"] - started,
            "reading": first["dividing into pages"] - first["reading"],
            "dividing+clustering": first["writing"] - first["dividing into pages"],
            # to the first page's line: a page's clustering counts as dividing
            "dividing": first["clustering pages"] - first["dividing into pages"],
            "clustering": first["writing"] - first["clustering pages"],
            "writing": first["done"] - first["writing"],
            "exit": ended - first["done"]}


def dask_row(name, mode, metadata, results, dividing):
    """One CSV row: medians over `results` (seconds, MB, atoms/s)."""
    def median(key):
        return statistics.median(r["stages"][key] for r in results)

    clustering = median("dividing+clustering") - dividing
    atoms = metadata["atoms"]
    worker_rss = [statistics.median(r["worker_rss"][i] for r in results)
                  for i in range(min(len(r["worker_rss"]) for r in results))]
    worker_uss = [statistics.median(r["worker_uss"][i] for r in results)
                  for i in range(min(len(r["worker_uss"]) for r in results))]
    return {
        "data_set": name, "mode": mode, "workers": WORKERS, "atoms": atoms,
        "pages": metadata["pages"], "runs": len(results),
        "wall_s_median": statistics.median(r["wall_s"] for r in results),
        "startup_s": median("startup"), "reading_s": median("reading"),
        "dividing_s": dividing, "clustering_s": clustering, "writing_s": median("writing"),
        "exit_s": median("exit"),
        "clustering_atoms_per_s_per_worker": atoms / (clustering * WORKERS),
        "worker_cpu_s": statistics.median(r["worker_cpu_s"] for r in results),
        "clustering_atoms_per_cpu_s": atoms / statistics.median(
            r["worker_cpu_s"] for r in results),
        "client_peak_rss_mb": statistics.median(r["client_rss"] for r in results) / 1e6,
        "client_peak_uss_mb": statistics.median(r["client_uss"] for r in results) / 1e6,
        "client_bytes_per_atom": statistics.median(r["client_rss"] for r in results) / atoms,
        "scheduler_peak_rss_mb": statistics.median(r["scheduler_rss"] for r in results) / 1e6,
        "worker_peak_rss_mb": " ".join(f"{v / 1e6:.0f}" for v in worker_rss),
        "worker_peak_uss_mb": " ".join(f"{v / 1e6:.0f}" for v in worker_uss),
        "same_file": None,
        "note": ("median of %d runs" % len(results) if len(results) > 1 else "one run")
        + f"; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at its end",
    }


def scaling_model(rows):
    """
    Amdahl's law from the largest data set measured, for :data:`TARGET_ATOMS` atoms on N
    workers, per mode: the client's serial stages (reading, dividing, writing) scale with
    the atoms and run once; clustering scales with the atoms and divides by N at the
    measured throughput of a worker that has a core to itself (atoms per CPU second of the
    workers: on a shared machine their wall time also counts the others' work); start-up
    and exit are fixed. Dask's own cost per page (the scheduler, moving page arrays) is in
    the Dask workers' CPU time and the clustering stage's wall time, not separated.

    Returns
    -------
    list of dict
        ``predicted_s`` for each N in :data:`MODEL_WORKERS`, and the limit ``serial_s``.
    """
    largest = max(row["atoms"] for row in rows)
    out = []
    for row in (r for r in rows if r["atoms"] == largest):
        scale = TARGET_ATOMS / row["atoms"]
        serial = (row["reading_s"] + row["dividing_s"] + row["writing_s"]) * scale
        fixed = row["startup_s"] + row["exit_s"]
        rate = row["clustering_atoms_per_cpu_s"]
        for workers in MODEL_WORKERS:
            clustering = TARGET_ATOMS / (rate * workers)
            out.append({
                "basis": row["data_set"], "mode": row["mode"], "atoms": TARGET_ATOMS,
                "workers": workers, "atoms_per_cpu_s": rate,
                "serial_s": serial + fixed, "clustering_s": clustering,
                "predicted_s": serial + fixed + clustering,
                "speedup_vs_1": (serial + fixed + TARGET_ATOMS / rate)
                / (serial + fixed + clustering),
                "serial_share": (serial + fixed) / (serial + fixed + clustering),
            })
    return out


def chart_dask(rows, scaling, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (ax_time, ax_memory, ax_model) = plt.subplots(1, 3, figsize=(16, 4.8))
    stages = ("startup_s", "reading_s", "dividing_s", "clustering_s", "writing_s", "exit_s")
    labels = [f"{r['data_set']}\n{r['mode']}" for r in rows]
    bottom = np.zeros(len(rows))
    for stage in stages:
        values = np.array([r[stage] / r["wall_s_median"] for r in rows])
        ax_time.bar(labels, values, bottom=bottom, label=stage.removesuffix("_s"))
        bottom += values
    for index, row in enumerate(rows):
        ax_time.text(index, 1.02, f"{row['wall_s_median']:.0f} s", ha="center")
    ax_time.set(ylabel="share of the wall time", ylim=(0, 1.12),
                title=f"build --flatten, {WORKERS} workers: the client's stages")
    ax_time.legend(fontsize=8, loc="lower right")

    width = 0.25
    x = np.arange(len(rows))
    worker_max = [max(map(float, r["worker_peak_rss_mb"].split())) for r in rows]
    ax_memory.bar(x - width, [r["client_peak_rss_mb"] for r in rows], width, label="client")
    ax_memory.bar(x, [r["scheduler_peak_rss_mb"] for r in rows], width, label="scheduler")
    ax_memory.bar(x + width, worker_max, width, label="largest worker")
    ax_memory.set(xticks=x, xticklabels=labels, ylabel="peak memory (MB)",
                  title="peak memory per process (RSS)")
    ax_memory.legend(fontsize=8)

    for mode in dict.fromkeys(r["mode"] for r in scaling):
        mine = [r for r in scaling if r["mode"] == mode]
        line, = ax_model.loglog([r["workers"] for r in mine],
                                [r["predicted_s"] / 3600 for r in mine], "o-",
                                label=f"{mode} ({mine[0]['atoms_per_cpu_s']:,.0f} "
                                      "atoms/s per worker)")
        ax_model.axhline(mine[0]["serial_s"] / 3600, color=line.get_color(), ls=":",
                         label=f"{mode}: serial limit {mine[0]['serial_s'] / 60:.0f} min")
    ax_model.set(xlabel="workers", ylabel="hours", title=f"model: {TARGET_ATOMS:.0e} atoms "
                 f"(from {scaling[0]['basis']})")
    ax_model.legend(fontsize=8)
    for axis in (ax_time, ax_memory, ax_model):
        axis.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    print(f"bench: wrote {path}", file=sys.stderr)


def write_csv(path, rows):
    with open(path, "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"bench: wrote {path}", file=sys.stderr)


def chart(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (ax_points, ax_error, ax_iou) = plt.subplots(1, 3, figsize=(15, 4.5))
    for method in METHODS:
        mine = [r for r in rows if r["method"] == method]
        levels = [r["level"] for r in mine]
        label = f"{method} ({mine[0]['build_s']:.1f} s)"
        ax_points.semilogy(levels, [r["points"] for r in mine], "o-", label=label)
        ax_error.plot([r["points_fraction"] for r in mine[1:]],
                      [r["displacement_mean_A"] for r in mine[1:]], "o-", label=method)
        ax_iou.plot([r["points_fraction"] for r in mine[1:]],
                    [r["volume_iou_mean"] for r in mine[1:]], "o-", label=method)
    ax_points.set(xlabel="level", ylabel="points", title="1sva assembly 1: points per level")
    ax_error.set(xscale="log", xlabel="points / atoms", ylabel="mean displacement (Å)",
                 title="error against size (levels 1–7)")
    ax_iou.set(xscale="log", xlabel="points / atoms", ylabel="volume IoU vs atoms",
               title="volume coverage against size (3 pages)")
    for axis in (ax_points, ax_error, ax_iou):
        axis.grid(alpha=0.3)
        axis.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    print(f"bench: wrote {path}", file=sys.stderr)


if __name__ == "__main__":
    main()
