"""
The errors that molod reports to users.

Each message is one line that names the file and the problem; the command line prints it
without a traceback, and the Blender layer shows it in the UI.
"""

import stat

__all__ = ["InputError", "LodFormatError", "file_kind"]


class InputError(Exception):
    """A structure file, a parameter or an output path that molod cannot use."""


class LodFormatError(InputError):
    """A ``.lod`` file that is missing, truncated, corrupted or of another version."""


def file_kind(mode):
    """What something of file `mode` (``os.stat``'s ``st_mode``) that is no regular file is,
    as words for a message: ``a folder``, ``a FIFO``, ``a character device``, ..."""
    for test, words in ((stat.S_ISDIR, "a folder"), (stat.S_ISCHR, "a character device"),
                        (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO"),
                        (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return words
    return "not a regular file"
