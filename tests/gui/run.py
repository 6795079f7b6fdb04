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
   ``../shared/data/1f2n.cif`` (assembly 1), with a clean user extension folder,
4. prints every check of ``OUT/result.json`` and where the screenshots are, and exits 1 when a
   check failed, the script did not finish or the screenshots are missing.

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
SCRIPT = Path(__file__).resolve().parent / "viewport_check.py"
STRUCTURE, ASSEMBLY = "1f2n.cif", "1"
SCREENSHOTS = ("viewport", "molecule-only", "cube-only", "window")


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
    """The folder the rig copies to /src: the zip, the structure, config.json."""
    structure = DATA / STRUCTURE
    if not structure.is_file():
        fail(f"{structure} is missing (the GUI test imports it)")
    shutil.rmtree(src, ignore_errors=True)
    src.mkdir(parents=True)
    for path in (zip_path, structure):
        try:
            os.link(path, src / path.name)
        except OSError:
            shutil.copy2(path, src / path.name)
    (src / "config.json").write_text(json.dumps(
        {"zip": zip_path.name, "structure": structure.name, "assembly": ASSEMBLY}))


def clean_blender_user_state():
    """Installed extensions, their wheels and caches from earlier runs would hide a zip that
    lacks something: the run starts from Blender's factory state."""
    config = RIG_ROOT / "root" / ".config" / "blender"
    for extensions in config.glob("*/extensions"):
        shutil.rmtree(extensions)


def report(out, wall):
    result_path = out / "result.json"
    if not result_path.is_file():
        _log_tail(out)
        fail(f"{result_path} was not written: Blender did not run the script")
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
    missing = [name for name in SCREENSHOTS if not (out / f"{name}.png").is_file()]
    for name in SCREENSHOTS:
        if name not in missing:
            print(f"gui-test: screenshot {name}: {out / (name + '.png')}")
    _check_png(out / "viewport.png")
    timings = result.get("timings", {})
    print(f"gui-test: Blender {result.get('blender')}, script {timings.get('total_s')} s "
          f"(install {timings.get('install_s')} s, import {timings.get('import_s')} s), "
          f"whole run {wall:.0f} s; rig screenshots every 15 s: {out}/screen-*.png")
    problems = []
    if "fatal" in result:
        problems.append(f"the script stopped: {result['fatal'].strip().splitlines()[-1]}")
    if failed:
        problems.append(f"{len(failed)} of {len(result['checks'])} checks failed: "
                        + "; ".join(c["name"] for c in failed))
    if missing:
        problems.append(f"screenshots missing: {', '.join(missing)}")
    if not result.get("checks"):
        problems.append("no checks ran")
    if problems:
        _log_tail(out)
        fail(" | ".join(problems))
    print(f"gui-test: OK, {len(result['checks'])} checks passed", flush=True)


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
    parser.add_argument("--timeout", type=int, default=600,
                        help="seconds before the rig kills Blender (default 600)")
    args = parser.parse_args(argv)
    started = time.time()
    setup_rig()
    zip_path = args.zip.resolve() if args.zip else build_zip()
    out = args.out.resolve()
    src = out.parent / (out.name + "-src")
    stage(zip_path, src)
    clean_blender_user_state()
    shutil.rmtree(out, ignore_errors=True)
    print(f"gui-test: running {SCRIPT.name} in Blender with {zip_path.name} "
          f"(up to {args.timeout} s)", flush=True)
    environment = dict(os.environ, RIG_TIMEOUT=str(args.timeout), RIG_SHOT_EVERY="15")
    rig = subprocess.run(["sh", str(RIG), "run", str(src), str(SCRIPT), str(out)],
                         env=environment, capture_output=True, text=True)
    shutil.rmtree(src, ignore_errors=True)
    if rig.returncode != 0:
        print(rig.stdout + rig.stderr)
        fail(f"the rig exited {rig.returncode}")
    report(out, time.time() - started)


if __name__ == "__main__":
    main()
