"""Running ``python -m preprocess`` as a user does, and what its errors must look like."""

import os
import subprocess
import sys

from conftest import ROOT


def run(*args, cwd=None):
    """``python -m preprocess ARGS`` in a fresh process, as a user would run it."""
    return subprocess.run([sys.executable, "-m", "preprocess", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)))


def expect_one_line_error(result, *fragments):
    """Exit status 2 and one error line (after any progress lines), no traceback, holding
    every one of `fragments`."""
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    errors = [line for line in lines if line.startswith("molod: error: ")]
    assert errors == lines[-1:], result.stderr
    assert "Traceback" not in result.stderr
    for fragment in fragments:
        assert fragment in errors[0]
