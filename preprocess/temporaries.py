"""
The temporaries a build makes beside its output: the ``.partial`` file a ``.lod`` is written
to before it is renamed into place (:class:`.lodfile.LodWriter`), and the ``.spill`` folder of
an out-of-core build (:mod:`.outofcore`).

Each is named ``.NAME.PID.TOKEN<suffix>`` (:func:`temporary_name`; the PID says which process
made it, for people) and held by its build, from the moment it is made until it is removed or
renamed into place, with an exclusive ``flock`` on the temporary itself: the file, or the
folder opened as a directory (:class:`Held`). The kernel drops a process's locks when it dies,
however it dies, so a temporary nobody holds is one whose build is gone (killed with SIGKILL,
the machine stopped), and the next build of the same output, of either kind, removes it
(:func:`remove_stale_temporaries`); one that a running build holds is never touched. The PID
in the name decides nothing: process ids are reused, and the digits of another output's name
(``model.lod.424242.lod``) are no PID at all, which is also why names are matched exactly.

A forked child (a clustering worker) closes its inherited descriptors of held temporaries
as it starts: a ``flock`` belongs to the open file description, which a fork shares, so a
worker that outlived its build would otherwise keep the build's leftovers "held".

POSIX only (``fcntl``): :mod:`.lodfile` imports this module when a ``.lod`` is written, not
when one is read.
"""

import errno
import fcntl
import glob
import os
import re
import secrets
import shutil
import stat
from pathlib import Path

from .errors import file_kind

__all__ = ["SUFFIXES", "temporary_name", "Held", "remove_stale_temporaries", "writable_output"]

#: The temporaries' kinds: a ``.lod`` being written, an out-of-core build's spill folder.
SUFFIXES = (".partial", ".spill")
_TOKEN_BYTES = 8
# flags of a temporary file: a new file, failing where any file or link is at its name
_CREATE_NEW = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW
# How often a build makes its temporary anew when another build's cleanup removed it
# between its creation and its lock (builds of one output at the same moment).
_ATTEMPTS = 3

# Descriptors of the temporaries this process holds, closed in every forked child.
_HELD = set()


def _close_held_in_child():
    for descriptor in _HELD:
        os.close(descriptor)
    _HELD.clear()


os.register_at_fork(after_in_child=_close_held_in_child)


def writable_output(path):
    """
    The file a build of `path` writes, checked before any work: what is at `path` must be a
    regular file, or a link to one that this user made (followed: the file it names is
    replaced and the link kept; a link another user planted is not followed, as the kernel's
    ``protected_symlinks`` would not in a shared folder), and its folder must take a new
    file (a held temporary is made there and removed).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Path
        The file to write: `path`, or the file its link names.

    Raises
    ------
    ValueError
        A folder, device, FIFO or socket at `path`, a link to anything but a regular file
        (or to nothing), or another user's link; the message says which.
    OSError
        The folder cannot take a new file (missing, not writable, read-only).
    """
    path = Path(path)
    try:
        found = os.lstat(path)
    except FileNotFoundError:
        found = None
    if found is not None and stat.S_ISLNK(found.st_mode):
        if found.st_uid != os.geteuid():
            raise ValueError("a link of another user's, which a build does not follow")
        target = Path(os.path.realpath(path))
        if not target.exists():
            raise ValueError(f"a link to {target}, which does not exist")
        if not target.is_file():
            raise ValueError(f"a link to {target}, which is not a regular file")
        path, found = target, os.stat(target)
    if found is not None and not stat.S_ISREG(found.st_mode):
        raise ValueError(f"{file_kind(found.st_mode)}, not a file: choose another output")
    Held(path).remove()
    return path


def temporary_name(path, suffix):
    """An unpredictable name beside `path` for a temporary of this process,
    ``.NAME.PID.TOKEN<suffix>`` (`suffix` one of :data:`SUFFIXES`)."""
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(_TOKEN_BYTES)}"
                          f"{suffix}")


def _pattern(path):
    """The names :func:`temporary_name` gives temporaries of `path`, and no others."""
    return re.compile(re.escape(f".{path.name}.") + rf"[0-9]+\.[0-9a-f]{{{2 * _TOKEN_BYTES}}}"
                      + "(?:" + "|".join(map(re.escape, SUFFIXES)) + ")")


class Held:
    """
    A temporary beside `output` that this build made and holds: a new file (``.partial``,
    `folder` false) or folder (``.spill``), at :attr:`path`, locked through
    :attr:`descriptor` (the file's, opened for writing; the folder's, read-only) until
    :meth:`remove` or :meth:`release`.

    Raises
    ------
    OSError
        It cannot be made (anything at its name, even a link: ``EEXIST``) or locked.
    """

    def __init__(self, output, folder=False):
        self.folder = folder
        for _ in range(_ATTEMPTS):
            path = temporary_name(output, ".spill" if folder else ".partial")
            descriptor = _create(path, folder)
            try:
                fcntl.flock(descriptor, fcntl.LOCK_EX)  # waits only on a cleaner looking at it
            except BaseException:
                _remove(path, folder)
                os.close(descriptor)
                raise
            if _names(path, descriptor):
                self.path, self.descriptor = path, descriptor
                _HELD.add(descriptor)
                return
            os.close(descriptor)  # another build's cleanup took it before it was locked
        raise OSError(errno.EAGAIN, "other builds of it removed its temporaries as they were "
                      "made", str(path))

    def remove(self):
        """Remove the temporary, still holding it (so no cleaner races this build), then
        let it go."""
        if self.descriptor is not None:
            try:
                _remove(self.path, self.folder)
            finally:
                self.release()

    def release(self):
        """Let the temporary go without removing it: what a ``.partial`` renamed into place
        needs."""
        if self.descriptor is not None:
            _HELD.discard(self.descriptor)
            os.close(self.descriptor)
            self.descriptor = None


def _create(path, folder):
    """A new file or folder at `path` and a descriptor of it (not inherited by programs
    this one runs: Python opens every descriptor close-on-exec)."""
    if not folder:
        return os.open(path, _CREATE_NEW, 0o666)
    os.mkdir(path, 0o700)
    try:
        return os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except BaseException:
        os.rmdir(path)
        raise


def _remove(path, folder):
    if folder:
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def _names(path, descriptor):
    """Whether `path` (not following a link) is still the file or folder `descriptor`
    has open."""
    try:
        named = os.stat(path, follow_symlinks=False)
    except FileNotFoundError:
        return False
    opened = os.fstat(descriptor)
    return (named.st_dev, named.st_ino) == (opened.st_dev, opened.st_ino)


def remove_stale_temporaries(path):
    """
    Remove the temporaries (``.partial`` files and ``.spill`` folders) that builds of `path`
    left beside it and no running build holds: those of builds that could not clean up
    (killed with SIGKILL, the machine stopped). A link at such a name, or anything but a
    file or a folder, is not a temporary of molod's and stays.
    """
    pattern = _pattern(path)
    for candidate in path.parent.glob(f".{glob.escape(path.name)}.*"):
        if pattern.fullmatch(candidate.name):
            _remove_unheld(candidate)


def _remove_unheld(path):
    """Remove the file or folder `path` if no process holds its lock: locked here without
    waiting, removed while locked, so that no build takes it up meanwhile."""
    try:
        # O_NONBLOCK: a FIFO planted at the name must not stop the build
        descriptor = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:  # a link (ELOOP), gone already, not ours to read
        return
    try:
        kind = os.fstat(descriptor).st_mode
        if not (stat.S_ISREG(kind) or stat.S_ISDIR(kind)):
            return
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:  # a running build holds it
            return
        # a finished .partial may have been renamed into place between opening and locking
        if _names(path, descriptor):
            _remove(path, stat.S_ISDIR(kind))
    finally:
        os.close(descriptor)
