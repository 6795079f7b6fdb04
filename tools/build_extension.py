"""
Build molod's installable Blender extension zips, one per platform, without a Blender binary.

    .venv/bin/python tools/build_extension.py [--platform linux-x64 ...] [--output-dir DIR]

The extension is the repository root: ``blender_manifest.toml``, ``__init__.py`` and the
packages ``molod_addon/``, ``preprocess/`` and ``shaders/``. They are copied into
``build/extension/stage/`` together with the wheels of fastcluster, biotite, dask.distributed
(imports clustering on Dask: the add-on's Dask scheduler preference) and their whole
dependency closure (numpy excepted: Blender ships it) for Python 3.11 (Blender 4.2-5.0) and
3.13 (Blender 5.1+), and a copy of the manifest that lists ``wheels`` and ``platforms``. Blender's
own extension tool (``blender_ext.py``, shipped inside the ``bpy`` wheel) then builds one zip per
platform (``--split-platforms``) into ``build/extension/`` and validates each, with Blender's
list of valid tags.

Wheels are downloaded with ``pip download`` from PyPI once and cached under ``build/wheels/``
(per platform and Python), so later runs are offline. The versions are the pins of
``requirements.txt``; the closure is resolved from the ``Requires-Dist`` metadata of the wheels
themselves, with environment markers evaluated for each target platform and Python. A wheel that
does not exist for a platform/Python combination is an error (one line naming it), never skipped.
"""

from __future__ import annotations

import argparse
import email.parser
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parent.parent

# What the extension contains, relative to the repository root.
TOP_FILES = ("__init__.py",)
PACKAGES = ("molod_addon", "preprocess", "shaders")
IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "*.pyo", "*.lod", ".*", "*.partial", "*~",
                                "*.orig", "*.rej")

# What molod imports itself; everything these need is bundled too. distributed brings dask
# and its closure (some 4-5 MiB of wheels per platform; pure Python but for msgpack, psutil,
# pyyaml, markupsafe and tornado), so that `build --scheduler` runs in Blender's own Python.
ROOTS = ("fastcluster", "biotite", "distributed")
# Provided by Blender's own Python (numpy 1.26 in Blender 4.2-5.0, 2.x with Python 3.13).
PROVIDED_BY_BLENDER = {"numpy"}

# Python versions of the Blender releases supported: 3.11 for Blender 4.2-5.0, 3.13 for
# Blender 5.1+ (and Debian's Blender 4.3).
PYTHONS = ("3.11", "3.13")

# Versions that differ from requirements.txt for one Python. fastcluster 1.2.6 (the pin: 1.3.0
# breaks 'centroid' on numpy 1.26, which Blender 4.2-5.0 bundle) has no cp313 wheels at all;
# Python 3.13 Blenders bundle numpy 2.x, where 1.3.0 is the release built for them.
PIN_OVERRIDES = {
    "3.13": {"fastcluster": "1.3.0"},
}

# Blender platform -> pip --platform tags (pip 23 does not expand manylinux_2_x itself, but it
# expands macosx_X_Y to every older macOS and to universal2) and the marker environment.
# Linux: Blender 4.2+ needs glibc 2.28. macOS: Blender 4.2+ needs macOS 11.2; the arm64 wheels
# of scipy start at macOS 12, so macOS 12 is the floor of the macOS zips.
PLATFORMS = {
    "linux-x64": {
        "pip": [f"manylinux_2_{minor}_x86_64" for minor in range(28, 4, -1)]
        + ["manylinux2014_x86_64", "manylinux2010_x86_64", "manylinux1_x86_64"],
        "markers": {"sys_platform": "linux", "platform_system": "Linux",
                    "platform_machine": "x86_64", "os_name": "posix"},
    },
    "macos-arm64": {
        "pip": ["macosx_12_0_arm64"],
        "markers": {"sys_platform": "darwin", "platform_system": "Darwin",
                    "platform_machine": "arm64", "os_name": "posix"},
    },
    "macos-x64": {
        "pip": ["macosx_12_0_x86_64"],
        "markers": {"sys_platform": "darwin", "platform_system": "Darwin",
                    "platform_machine": "x86_64", "os_name": "posix"},
    },
    "windows-x64": {
        "pip": ["win_amd64"],
        "markers": {"sys_platform": "win32", "platform_system": "Windows",
                    "platform_machine": "AMD64", "os_name": "nt"},
    },
}


# What pip prints when the index cannot be reached (as opposed to a wheel that does not exist).
NETWORK_ERRORS = ("NewConnectionError", "Could not fetch URL", "ConnectTimeoutError",
                  "ReadTimeoutError", "Max retries exceeded", "ProxyError",
                  "Temporary failure in name resolution")


class BuildError(Exception):
    """A problem reported as one line: ``build_extension: error: ...``."""


# ---------------------------------------------------------------------------------------------
# Blender's extension tool, from the bpy wheel


def blender_tools() -> tuple[Path, Path]:
    """blender_ext.py and Blender's tags.py from the installed bpy package (not imported)."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise BuildError("the bpy package is not installed in this Python (run make first)")
    bpy_dir = Path(next(iter(spec.submodule_search_locations)))

    def version_key(path: Path) -> Version:
        try:
            return Version(path.name)
        except ValueError:
            return Version("0")

    versions = sorted((p for p in bpy_dir.iterdir()
                       if p.is_dir() and re.fullmatch(r"\d+\.\d+", p.name)), key=version_key)
    for version_dir in reversed(versions):
        scripts = version_dir / "scripts"
        ext = scripts / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
        tags = scripts / "modules" / "_bpy_internal" / "extensions" / "tags.py"
        if ext.is_file() and tags.is_file():
            return ext, tags
    raise BuildError(f"{bpy_dir}: no */scripts/addons_core/bl_pkg/cli/blender_ext.py "
                     "in the bpy package")


def run_blender_ext(blender_ext: Path, *args: str) -> str:
    proc = subprocess.run([sys.executable, str(blender_ext), *args],
                          capture_output=True, text=True)
    output = (proc.stdout + proc.stderr).strip()
    if proc.returncode != 0:
        detail = " ".join(line.strip() for line in output.splitlines() if line.strip())
        raise BuildError(f"blender_ext.py {args[0]} failed: {detail}")
    return output


# ---------------------------------------------------------------------------------------------
# Wheels


def read_pins(requirements: Path) -> dict[str, str]:
    pins = {}
    for line in requirements.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        match = re.fullmatch(r"([A-Za-z0-9][A-Za-z0-9._-]*)\s*==\s*([^\s;]+)", line)
        if match:
            pins[canonicalize_name(match[1])] = match[2]
    return pins


def wheel_file_name(dist: str) -> str:
    """The distribution part of a wheel file name (``charset_normalizer``)."""
    return re.sub(r"[-_.]+", "_", dist).lower()


def cached_wheel(cache: Path, dist: str, version: str) -> Path | None:
    prefix = f"{wheel_file_name(dist)}-{version}-"
    for path in sorted(p for p in cache.glob("*.whl") if p.name.lower().startswith(prefix.lower())):
        if zipfile.is_zipfile(path):
            return path
        path.unlink()                 # an interrupted download: fetch it again
    return None


def wheel_requires(wheel: Path) -> list[Requirement]:
    with zipfile.ZipFile(wheel) as zf:
        names = [n for n in zf.namelist() if re.fullmatch(r"[^/]+\.dist-info/METADATA", n)]
        if len(names) != 1:
            raise BuildError(f"{wheel}: no single .dist-info/METADATA in the wheel")
        metadata = email.parser.BytesParser().parsebytes(zf.read(names[0]), headersonly=True)
    return [Requirement(value) for value in metadata.get_all("Requires-Dist") or []]


def pip_download(cache: Path, platform: str, python: str, wanted: list[tuple[str, str]]) -> None:
    """Download the wheels ``wanted`` ([(dist, version)]) into ``cache``, or fail naming one."""
    abi = "cp" + python.replace(".", "")
    command = [sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
               "--only-binary=:all:", "--no-deps", "--implementation", "cp",
               "--python-version", python, "--abi", abi, "--abi", "abi3", "--abi", "none",
               "-d", str(cache)]
    for tag in PLATFORMS[platform]["pip"]:
        command += ["--platform", tag]

    def attempt(items: list[tuple[str, str]]) -> subprocess.CompletedProcess:
        return subprocess.run(command + [f"{d}=={v}" for d, v in items],
                              capture_output=True, text=True)

    def unreachable(output: str) -> str | None:
        for line in output.splitlines():
            if any(sign in line for sign in NETWORK_ERRORS):
                match = re.search(r"Failed to establish a new connection: [^')\"]*"
                                  r"|Temporary failure in name resolution|timed out", line)
                return match[0] if match else line.strip()[:160]
        return None

    where = f"{platform}, Python {python} ({abi}-{PLATFORMS[platform]['pip'][0]})"
    cache.mkdir(parents=True, exist_ok=True)
    proc = attempt(wanted)
    if proc.returncode == 0:
        return
    if (reason := unreachable(proc.stdout + proc.stderr)) is not None:
        raise BuildError(f"pip could not reach the package index to download "
                         f"{', '.join(f'{d}=={v}' for d, v in wanted)} for {where}: {reason}")
    # Find which one failed, and why.
    for dist, version in wanted:
        proc = attempt([(dist, version)])
        if proc.returncode == 0:
            continue
        output = proc.stdout + proc.stderr
        if "No matching distribution found" in output:
            raise BuildError(f"no wheel of {dist}=={version} for {where} on the package index")
        lines = [line.strip() for line in output.splitlines() if line.strip()]
        reason = lines[-1] if lines else f"exit status {proc.returncode}"
        raise BuildError(f"pip download {dist}=={version} for {where} failed: {reason}")
    raise BuildError(f"pip download for {where} failed, but each wheel alone works")


def resolve_wheels(cache_root: Path, platform: str, python: str,
                   pins: dict[str, str]) -> list[Path]:
    """The wheels of ROOTS and their whole dependency closure for one platform and Python."""
    cache = cache_root / platform / ("cp" + python.replace(".", ""))
    overrides = {canonicalize_name(k): v for k, v in PIN_OVERRIDES.get(python, {}).items()}
    environment = default_environment()
    environment.update(PLATFORMS[platform]["markers"])
    environment.update(python_version=python, python_full_version=python + ".0",
                       implementation_name="cpython", platform_python_implementation="CPython",
                       extra="")

    def version_of(dist: str, required_by: str) -> str:
        version = overrides.get(dist) or pins.get(dist)
        if version is None:
            raise BuildError(f"{dist} (needed by {required_by}) is not pinned in requirements.txt")
        return version

    wheels: dict[str, Path] = {}
    pending = [(name, version_of(name, "molod")) for name in map(canonicalize_name, ROOTS)]
    while pending:
        missing = [(d, v) for d, v in pending if cached_wheel(cache, d, v) is None]
        if missing:
            pip_download(cache, platform, python, missing)
        following = []
        for dist, version in pending:
            wheel = cached_wheel(cache, dist, version)
            if wheel is None:
                raise BuildError(f"pip reported success, but no {dist}-{version} wheel is in "
                                 f"{cache}")
            wheels[dist] = wheel
            for requirement in wheel_requires(wheel):
                if requirement.marker is not None and not requirement.marker.evaluate(environment):
                    continue
                name = canonicalize_name(requirement.name)
                if name in PROVIDED_BY_BLENDER or name in wheels or name in dict(following) \
                        or name in dict(pending):
                    continue
                pinned = version_of(name, f"{dist} {version}")
                if not requirement.specifier.contains(pinned, prereleases=True):
                    raise BuildError(f"{dist} {version} needs {requirement}, "
                                     f"but {name}=={pinned} is pinned")
                following.append((name, pinned))
        pending = following
    return sorted(wheels.values(), key=lambda p: p.name)


# ---------------------------------------------------------------------------------------------
# Staging and building


def stage_manifest(manifest_text: str, platforms: list[str], wheels: list[str]) -> str:
    """The committed manifest with ``platforms`` and ``wheels`` added before its first table."""
    def toml_list(items: list[str]) -> str:
        return "[\n" + "".join(f'  "{item}",\n' for item in items) + "]\n"

    added = ("# Added by tools/build_extension.py.\n"
             f"platforms = {toml_list(platforms)}"
             f"wheels = {toml_list(wheels)}\n")
    lines = manifest_text.splitlines(keepends=True)
    first_table = next((i for i, line in enumerate(lines) if re.match(r"\s*\[", line)), len(lines))
    return "".join(lines[:first_table]) + added + "".join(lines[first_table:])


def link_or_copy(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def build(platforms: list[str], output_dir: Path, cache_root: Path) -> list[Path]:
    blender_ext, tags = blender_tools()
    manifest_path = ROOT / "blender_manifest.toml"
    manifest_text = manifest_path.read_text()
    manifest = tomllib.loads(manifest_text)
    for key in ("wheels", "platforms"):
        if key in manifest:
            raise BuildError(f"{manifest_path}: '{key}' is added by this script, "
                             "not the committed manifest")
    # The committed manifest must be valid on its own (a checkout uses it as it is).
    run_blender_ext(blender_ext, "validate", "--valid-tags", str(tags), str(ROOT))

    pins = read_pins(ROOT / "requirements.txt")
    wheels: dict[str, Path] = {}          # file name -> cached wheel (pure wheels once)
    expected: dict[str, set[str]] = {}    # platform -> the wheel file names its zip must hold
    for platform in platforms:
        expected[platform] = set()
        for python in PYTHONS:
            for wheel in resolve_wheels(cache_root, platform, python, pins):
                wheels.setdefault(wheel.name, wheel)
                expected[platform].add(wheel.name)

    stage = output_dir / "stage"
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir(parents=True)
    for name in TOP_FILES:
        shutil.copy2(ROOT / name, stage / name)
    for package in PACKAGES:
        shutil.copytree(ROOT / package, stage / package, ignore=IGNORE)
    (stage / "wheels").mkdir()
    for name, wheel in sorted(wheels.items()):
        link_or_copy(wheel, stage / "wheels" / name)
    (stage / "blender_manifest.toml").write_text(
        stage_manifest(manifest_text, platforms, [f"./wheels/{name}" for name in sorted(wheels)]))

    version = manifest["version"]
    zips = {p: output_dir / f"{manifest['id']}-{version}-{p.replace('-', '_')}.zip"
            for p in platforms}
    for path in zips.values():
        path.unlink(missing_ok=True)
    run_blender_ext(blender_ext, "build", "--source-dir", str(stage),
                    "--output-dir", str(output_dir), "--split-platforms", "--valid-tags", str(tags))
    for platform, path in zips.items():
        if not path.is_file():
            raise BuildError(f"blender_ext.py build did not write {path}")
        run_blender_ext(blender_ext, "validate", "--valid-tags", str(tags), str(path))
        check_zip(path, expected[platform])
    return list(zips.values())


def check_zip(path: Path, expected_wheels: set[str]) -> None:
    """The zip holds exactly the wheels resolved for its platform, each listed in its manifest
    (Blender's validate checks neither)."""
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
        manifest = tomllib.loads(zf.read("blender_manifest.toml").decode())
    generated = manifest.get("build", {}).get("generated", {})
    listed = {w.removeprefix("./") for w in generated.get("wheels", [])}
    in_zip = {n for n in names if n.startswith("wheels/")}
    want = {f"wheels/{name}" for name in expected_wheels}
    for problem, found in (("is missing", want - in_zip), ("should not be there", in_zip - want),
                           ("is not listed in its manifest", want - listed),
                           ("is listed in its manifest but absent", listed - in_zip)):
        if found:
            raise BuildError(f"{path}: {sorted(found)[0]} {problem}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="build_extension",
                                     description=__doc__.strip().split("\n\n")[0])
    parser.add_argument("--platform", action="append", choices=sorted(PLATFORMS), metavar="NAME",
                        help="build only this platform (repeatable; one of "
                        f"{', '.join(PLATFORMS)})")
    parser.add_argument("--output-dir", type=Path, default=ROOT / "build" / "extension",
                        help="where the zips go (default build/extension)")
    parser.add_argument("--wheel-cache", type=Path, default=ROOT / "build" / "wheels",
                        help="downloaded wheels, per platform and Python (default build/wheels)")
    args = parser.parse_args(argv)
    platforms = list(dict.fromkeys(args.platform or PLATFORMS))
    try:
        zips = build(platforms, args.output_dir.resolve(), args.wheel_cache.resolve())
    except BuildError as error:
        print(f"build_extension: error: {error}", file=sys.stderr)
        return 1
    for path in zips:
        print(f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}"
              f"  {path.stat().st_size / 2**20:.1f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
