"""Seeded random arguments to ``python -m molod_addon render``: every combination is either
taken, each setting within the range the settings table gives it, or refused in one line
naming the argument, before anything is opened or written (no traceback). A few of the
taken ones are rendered, to a picture."""

import math

import numpy as np
import pytest

from molod_addon.cli import parse_arguments
from molod_addon.core.settings import SETTINGS

from blender_scene import atoms_lod

CASES = 400
SEED = 28
PREFIX = "molod: error: python -m molod_addon"  # its own line, or argparse's for a type
# values of every kind a user or a script might pass
_NUMBERS = ["0", "-1", "1", "2.5", "7", "64", "65", "1e9", "1e309", "-1e309", "nan", "inf",
            "-inf", "1e-9", "0x10", "", "two", "３"]
_OWN = {"--width": _NUMBERS, "--height": _NUMBERS, "--lod": ["auto", "distance", "framerate",
                                                             "0", "2.5", "7", "8", "-1", "nan",
                                                             "x"],
        "--view": ["full", "close", "side"], "--grid": _NUMBERS, "--repeat": _NUMBERS,
        "--dof-focus": _NUMBERS, "--dof-fstop": _NUMBERS}
_SWITCHES = ["--orthographic", "--transparent"]


def _flags():
    """Each option and the values tried for it: the settings table's, and the command line's
    own."""
    flags = dict(_OWN)
    for setting in SETTINGS:
        if setting.flag is None:
            continue
        if setting.kind == "ENUM":
            flags[setting.flag] = [item.lower() for item, _, _ in setting.items] + ["nope"]
        elif setting.kind == "BOOL":
            _SWITCHES.append(setting.flag)
        else:
            flags[setting.flag] = _NUMBERS + [repr(setting.minimum), repr(setting.maximum)]
    return flags


def _within_the_table(args):
    """Every setting the arguments took lies within the table's range (None: not given,
    the setting keeps what it has)."""
    for setting in SETTINGS:
        value = getattr(args, setting.name, None)
        if setting.flag is None or setting.kind not in ("FLOAT", "INT") or value is None:
            continue
        assert math.isfinite(value), setting.name
        if setting.minimum is not None:
            assert value >= setting.minimum, (setting.name, value)
        if setting.maximum is not None:
            assert value <= setting.maximum, (setting.name, value)


def test_random_arguments_are_taken_within_range_or_refused_in_one_line(tmp_path, capsys):
    rng = np.random.default_rng(SEED)
    flags = _flags()
    names = sorted(flags)
    taken = refused = 0
    for case in range(CASES):
        argv = ["render", str(tmp_path / "in.lod"), "-o", str(tmp_path / "out.png")]
        for name in rng.choice(names, int(rng.integers(1, 5)), replace=False):
            argv += [name, str(rng.choice(flags[name]))]
        argv += [switch for switch in _SWITCHES if rng.random() < 0.1]
        try:
            args = parse_arguments(argv)
        except SystemExit as stopped:
            lines = capsys.readouterr().err.strip().splitlines()
            assert stopped.code == 2 and len(lines) == 1, (argv, lines)
            assert lines[0].startswith(PREFIX) and "Traceback" not in lines[0], argv
            refused += 1
        else:
            _within_the_table(args)
            taken += 1
    assert list(tmp_path.iterdir()) == []  # nothing opened, nothing written
    assert taken > 20 and refused > 100, (taken, refused)


def test_taken_random_arguments_render_a_picture(tmp_path):
    import subprocess
    import sys

    from conftest import ROOT

    lod = atoms_lod(tmp_path / "atoms.lod", [[0, 0, 0], [3, 0, 0], [0, 3, 0]])
    rng = np.random.default_rng(SEED)
    rendered = 0
    while rendered < 3:
        extra = []
        for setting in SETTINGS:
            if setting.flag and setting.kind == "FLOAT" and setting.minimum is not None \
                    and setting.maximum is not None and rng.random() < 0.3:
                extra += [setting.flag, repr(float(rng.uniform(setting.minimum,
                                                               min(setting.maximum, 100))))]
        out = tmp_path / f"case{rendered}.png"
        done = subprocess.run([sys.executable, "-m", "molod_addon", "render", str(lod), "-o",
                               str(out), "--width", "32", "--height", "24", *extra],
                              cwd=ROOT, capture_output=True, text=True)
        assert done.returncode == 0, (extra, done.stderr)
        assert out.stat().st_size > 0 and "Traceback" not in done.stderr
        rendered += 1
