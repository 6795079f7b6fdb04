"""
The add-on's errors are those of :mod:`preprocess.errors`: a ``.lod`` problem found while
reading a page reaches the sidebar, the render report and the command line as the one line
the reader wrote, naming the file.

InputError
    A structure file, a parameter or an output path that molod cannot use.
LodFormatError
    A ``.lod`` file that is missing, truncated, corrupt or of another version (an
    :class:`InputError`).
"""

from ._preprocess import InputError, LodFormatError

__all__ = ["InputError", "LodFormatError"]
