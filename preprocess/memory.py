"""
Memory sizes as users write them (``build --memory-limit 4GB``); no numpy, so that the
add-on can check its setting without importing the build.
"""

import re

from .errors import InputError

__all__ = ["parse_memory_limit"]

_UNITS = {"": 1, "B": 1, "KB": 10**3, "MB": 10**6, "GB": 10**9, "TB": 10**12,
          "KIB": 2**10, "MIB": 2**20, "GIB": 2**30, "TIB": 2**40}
_SIZE = re.compile(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*)\s*")


def parse_memory_limit(text):
    """
    Bytes of a memory size as a user writes it: ``4GB``, ``4 GB``, ``512MiB``, ``2.5e9``.

    Raises
    ------
    InputError
        Not a positive number with an optional unit (B, KB, MB, GB, TB, KiB, MiB, GiB, TiB).
    """
    match = _SIZE.fullmatch(text)
    unit = match.group(2).upper() if match else None
    if unit not in _UNITS or float(match.group(1)) <= 0:
        raise InputError(f"--memory-limit {text}: not a memory size (for example 4GB, "
                         "512MiB)")
    return int(float(match.group(1)) * _UNITS[unit])
