"""
molod in a real Blender window: ``make gui-test`` runs this.

    .venv/bin/python tests/gui/run.py [--zip ZIP] [--out build/gui] [--timeout S]

1. sets up the GUI rig (``../shared/tools/blender-gui-rig.sh setup``: Debian's Blender 4.3 with
   Mesa llvmpipe under Xvfb, in a chroot; idempotent). If the rig cannot be set up (not root,
   no debootstrap, no network, no rig script), it prints one line saying the GUI test was
   skipped and why, and exits 0. That is the only case that does not fail.
2. builds the extension zip with ``tools/build_extension.py --platform linux-x64`` (unless
   ``--zip`` names one),
3. runs ``tests/gui/viewport_check.py`` in the rig's Blender against the zip and
   ``../shared/data/1f2n.cif`` (assembly 1), with a clean user extension folder (results in
   OUT),
4. runs ``tests/gui/faults_check.py`` the same way, in a Blender of its own (bad input, a
   cancelled import of ``../shared/data/1sva.cif.gz`` assembly 1, a deleted .lod, a tiny GPU
   budget, undo/redo, F3, F12, save and reopen; results in OUT/faults),
5. runs ``tests/gui/scale_check.py`` the same way: a billion-atom lattice of 64 Empties of
   ``../shared/data/1M4X.cif`` assembly 1, imported instanced (results in OUT/scale),
6. prints every check of the three ``result.json`` files and where the screenshots are, and
   exits 1 when a check failed, a script did not finish or screenshots are missing.

``--only viewport``, ``--only faults`` or ``--only scale`` runs one of the scripts.

No pytest: the plain suite (``make test``) does not run this.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RIG = Path(os.environ.get("MOLOD_GUI_RIG", ROOT.parent / "shared" / "tools" / "blender-gui-rig.sh"))
RIG_ROOT = Path(os.environ.get("RIG_ROOT", Path.home() / ".cache" / "molod-gui-rig"))
DATA = ROOT.parent / "shared" / "data"
HERE = Path(__file__).resolve().parent
STRUCTURE, ASSEMBLY = "1f2n.cif", "1"
CANCEL_STRUCTURE, CANCEL_ASSEMBLY = "1sva.cif.gz", "1"  # ~12 s to build: time to press Esc
SCALE_STRUCTURE, SCALE_ASSEMBLY = "1M4X.cif", "1"  # 1,680 copies: a lattice of 64 is 10^9 atoms
# name -> (script, results folder under OUT ("" is OUT), screenshots it must write)
RUNS = {
    "viewport": (HERE / "viewport_check.py", "",
                 ("viewport", "molecule-only", "cube-only", "effects-ao", "effects-edges",
                  "effects-dof", "rendered", "window")),
    "faults": (HERE / "faults_check.py", "faults",
               ("cancel-during", "budget-tiny", "lod-gone-sidebar", "reopened")),
    "scale": (HERE / "scale_check.py", "scale", ("lattice-full", "lattice-close")),
}


def skip(reason):
    print(f"gui-test: SKIPPED (the Blender GUI rig cannot be set up): {reason}", flush=True)
    sys.exit(0)


def fail(message):
    print(f"gui-test: FAILED: {message}", flush=True)
    sys.exit(1)


def setup_rig():
    """Set the rig up, or skip when this machine cannot."""
    if not RIG.is_file():
        skip(f"{RIG} is missing")
    if os.name != "posix" or os.geteuid() != 0:
        skip("the rig needs root (debootstrap, chroot and bind mounts)")
    if not (RIG_ROOT / "usr" / "bin" / "blender").exists():
        print(f"gui-test: setting up the rig in {RIG_ROOT} (once, ~5 min, ~1.5 GB) ...",
              flush=True)
    result = subprocess.run(["sh", str(RIG), "setup"], capture_output=True, text=True)
    if result.returncode != 0:
        lines = [line for line in (result.stderr + result.stdout).splitlines() if line.strip()]
        skip(f"'{RIG} setup' exited {result.returncode}: "
             f"{lines[-1] if lines else 'no output'}")
    version = result.stdout.strip().splitlines()[-1] if result.stdout.strip() else "?"
    print(f"gui-test: rig ready ({version})", flush=True)


def build_zip():
    print("gui-test: building the extension (tools/build_extension.py --platform linux-x64)",
          flush=True)
    result = subprocess.run([sys.executable, str(ROOT / "tools" / "build_extension.py"),
                             "--platform", "linux-x64"], cwd=ROOT)
    if result.returncode != 0:
        fail(f"tools/build_extension.py exited {result.returncode}")
    zips = sorted((ROOT / "build" / "extension").glob("molod-*-linux_x64.zip"),
                  key=lambda p: p.stat().st_mtime)
    if not zips:
        fail("tools/build_extension.py wrote no build/extension/molod-*-linux_x64.zip")
    return zips[-1]


def stage(zip_path, src):
    """The folder the rig copies to /src: the zip, the structures, config.json and
    viewport_check.py (faults_check.py imports its helpers)."""
    structures = [DATA / STRUCTURE, DATA / CANCEL_STRUCTURE, DATA / SCALE_STRUCTURE]
    for structure in structures:
        if not structure.is_file():
            fail(f"{structure} is missing (the GUI test imports it)")
    shutil.rmtree(src, ignore_errors=True)
    src.mkdir(parents=True)
    for path in (zip_path, *structures):
        try:
            os.link(path, src / path.name)
        except OSError:
            shutil.copy2(path, src / path.name)
    shutil.copy2(RUNS["viewport"][0], src / RUNS["viewport"][0].name)
    (src / "config.json").write_text(json.dumps(
        {"zip": zip_path.name, "structure": STRUCTURE, "assembly": ASSEMBLY,
         "cancel_structure": CANCEL_STRUCTURE, "cancel_assembly": CANCEL_ASSEMBLY,
         "scale_structure": SCALE_STRUCTURE, "scale_assembly": SCALE_ASSEMBLY}))


def clean_blender_user_state():
    """Installed extensions, their wheels and caches from earlier runs would hide a zip that
    lacks something: the run starts from Blender's factory state."""
    config = RIG_ROOT / "root" / ".config" / "blender"
    for extensions in config.glob("*/extensions"):
        shutil.rmtree(extensions)


def report(label, out, screenshots, wall):
    """Print the checks of one script's run; returns what went wrong (empty when nothing)."""
    result_path = out / "result.json"
    print(f"gui-test: {label}: {result_path}", flush=True)
    if not result_path.is_file():
        _log_tail(out)
        return [f"{label}: {result_path} was not written: Blender did not run the script"]
    result = json.loads(result_path.read_text())
    failed = [c for c in result["checks"] if not c["ok"]]
    for c in result["checks"]:
        print(f"  {'PASS' if c['ok'] else 'FAIL'}  {c['name']}\n        {c['detail']}")
    for text in result.get("notes", []):
        print(f"gui-test: note: {text}")
    colour = result.get("colour", {})
    if colour.get("post_view_target"):
        print(f"gui-test: colour: the 3D view's framebuffer where POST_VIEW handlers draw is "
              f"{colour['post_view_target']}")
    missing = [name for name in screenshots if not (out / f"{name}.png").is_file()]
    shots = sorted(set(result.get("screenshots", {})) | set(screenshots) - set(missing))
    print(f"gui-test: screenshots in {out}: " + ", ".join(f"{name}.png" for name in shots))
    _check_png(out / f"{screenshots[0]}.png")
    timings = result.get("timings", {})
    print(f"gui-test: {label}: Blender {result.get('blender')}, script "
          f"{timings.get('total_s')} s (" + ", ".join(
              f"{key[:-2]} {value} s" for key, value in timings.items()
              if key not in ("total_s",)) + f"), rig run {wall:.0f} s; rig screenshots "
          f"every 15 s: {out}/screen-*.png")
    problems = []
    if "fatal" in result:
        problems.append(f"the script stopped: {result['fatal'].strip().splitlines()[-1]}")
    elif not result.get("finished"):
        problems.append("the script did not finish (Blender crashed, hung or was killed: see "
                        "blender.log)")
    if failed:
        problems.append(f"{len(failed)} of {len(result['checks'])} checks failed: "
                        + "; ".join(c["name"] for c in failed))
    if missing:
        problems.append(f"screenshots missing: {', '.join(missing)}")
    if not result.get("checks"):
        problems.append("no checks ran")
    if problems:
        _log_tail(out)
    else:
        print(f"gui-test: {label}: {len(result['checks'])} checks passed", flush=True)
    return [f"{label}: {problem}" for problem in problems]


def _check_png(path):
    """The screenshot is a real image of the window (when Pillow is at hand)."""
    try:
        from PIL import Image
    except ImportError:
        return
    if path.is_file():
        with Image.open(path) as image:
            print(f"gui-test: {path.name} is {image.size[0]}x{image.size[1]} {image.mode}")


def _log_tail(out, lines=40):
    log = out / "blender.log"
    if log.is_file():
        tail = log.read_text(errors="replace").splitlines()[-lines:]
        print("gui-test: last lines of blender.log:\n    " + "\n    ".join(tail))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    parser.add_argument("--zip", type=Path, help="use this extension zip instead of building")
    parser.add_argument("--out", type=Path, default=ROOT / "build" / "gui",
                        help="results and screenshots (default build/gui)")
    # the viewport script takes ~7.5 min alone on llvmpipe, ~10 min on two busy cores
    parser.add_argument("--timeout", type=int, default=900,
                        help="seconds before the rig kills Blender, per script (default 900)")
    parser.add_argument("--only", choices=sorted(RUNS), action="append",
                        help="run only this script (may be given twice)")
    args = parser.parse_args(argv)
    started = time.time()
    setup_rig()
    zip_path = args.zip.resolve() if args.zip else build_zip()
    out = args.out.resolve()
    src = out.parent / (out.name + "-src")
    stage(zip_path, src)
    shutil.rmtree(out, ignore_errors=True)
    environment = dict(os.environ, RIG_TIMEOUT=str(args.timeout), RIG_SHOT_EVERY="15")
    problems, checks = [], 0
    try:
        for label in [name for name in RUNS if not args.only or name in args.only]:
            script, folder, screenshots = RUNS[label]
            run_out = out / folder if folder else out
            clean_blender_user_state()
            print(f"gui-test: running {script.name} in Blender with {zip_path.name} "
                  f"(up to {args.timeout} s)", flush=True)
            run_started = time.time()
            rig = subprocess.run(["sh", str(RIG), "run", str(src), str(script), str(run_out)],
                                 env=environment, capture_output=True, text=True)
            if rig.returncode != 0:
                print(rig.stdout + rig.stderr)
                problems.append(f"{label}: the rig exited {rig.returncode}")
                continue
            problems += report(label, run_out, screenshots, time.time() - run_started)
            result_path = run_out / "result.json"
            if result_path.is_file():
                checks += len(json.loads(result_path.read_text()).get("checks", []))
    finally:
        shutil.rmtree(src, ignore_errors=True)
    wall = time.time() - started
    if problems:
        fail(" | ".join(problems) + f" (whole run {wall:.0f} s)")
    print(f"gui-test: OK, {checks} checks passed, whole run {wall:.0f} s", flush=True)


if __name__ == "__main__":
    main()
