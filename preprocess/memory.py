"""
Memory sizes as users write them (``build --memory-limit 4GB``); no numpy, so that the
add-on can check its setting without importing the build.
"""

import re

from .errors import InputError

__all__ = ["parse_memory_limit"]

#: The largest memory size taken (1 EiB), far beyond any machine's.
MAX_BYTES = 2**60
_UNITS = {"": 1, "B": 1, "KB": 10**3, "MB": 10**6, "GB": 10**9, "TB": 10**12,
          "KIB": 2**10, "MIB": 2**20, "GIB": 2**30, "TIB": 2**40}
_SIZE = re.compile(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*)\s*")


def parse_memory_limit(text):
    """
    Bytes of a memory size as a user writes it: ``4GB``, ``4 GB``, ``512MiB``, ``2.5e9``.

    Raises
    ------
    InputError
        Not a number of at least one byte and at most :data:`MAX_BYTES`, with an optional unit
        (B, KB, MB, GB, TB, KiB, MiB, GiB, TiB).
    """
    match = _SIZE.fullmatch(text)
    unit = match.group(2).upper() if match else None
    size = float(match.group(1)) * _UNITS[unit] if unit in _UNITS else 0.0
    # a size of no bytes, or beyond what any machine has (1e400GB is infinite as a float)
    if not 1 <= size <= MAX_BYTES:
        raise InputError(f"--memory-limit {text}: not a memory size (for example 4GB, "
                         "512MiB)")
    return int(size)
