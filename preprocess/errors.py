"""
The errors that molod reports to users.

Each message is one line that names the file and the problem; the command line prints it
without a traceback, and the Blender layer shows it in the UI.
"""

__all__ = ["InputError", "LodFormatError"]


class InputError(Exception):
    """A structure file, a parameter or an output path that molod cannot use."""


class LodFormatError(InputError):
    """A ``.lod`` file that is missing, truncated, corrupted or of another version."""
