"""
Fetching a structure from the PDB by its ID, off the UI thread.

The file is the entry's BinaryCIF from the RCSB's model server, ``{RCSB_URL}{id}.bcif``: the
one biotite's ``rcsb.fetch(id, "bcif")`` downloads. A :class:`FetchJob` downloads it in a
thread into a temporary file beside its target and renames that into place only once it is
complete, so a failed or cancelled download never leaves a partial file under the target's
name. Every failure is one line (:func:`fetch_error`). No ``bpy``.
"""

import errno
import http.client
import os
import re
import socket
import ssl
import tempfile
import threading
import urllib.error
import urllib.request
from pathlib import Path
from urllib.parse import urlsplit

from ._preprocess import InputError

__all__ = ["RCSB_URL", "TIMEOUT", "check_pdb_id", "fetch_target", "pdb_url", "fetch_error",
           "FetchJob"]

#: Where the RCSB serves BinaryCIF files (biotite's ``_bcif_url``).
RCSB_URL = "https://models.rcsb.org/"
#: Seconds to wait for a connection, and for each piece of the download.
TIMEOUT = 20.0
#: Bytes read at a time (a cancel is seen between two reads).
_CHUNK = 1 << 16
_PDB_ID = re.compile(r"[1-9][A-Za-z0-9]{3}")


def check_pdb_id(text):
    """
    The PDB ID `text` names, upper case (``" 1f2n "`` -> ``"1F2N"``).

    Raises
    ------
    InputError
        `text` is not a 4-character PDB ID (a digit from 1, then three letters or digits).
    """
    pdb_id = text.strip()
    if not _PDB_ID.fullmatch(pdb_id):
        raise InputError(f"{pdb_id or 'an empty name'} is not a PDB ID (4 characters: a digit, "
                         "then letters or digits, e.g. 1F2N)")
    return pdb_id.upper()


def fetch_target(folder, pdb_id):
    """Where entry `pdb_id` is kept in `folder`: ``folder / "1f2n.bcif"``."""
    return Path(folder) / f"{pdb_id.lower()}.bcif"


def pdb_url(pdb_id, base_url=RCSB_URL):
    """The address of entry `pdb_id`'s BinaryCIF under `base_url`."""
    return f"{base_url.rstrip('/')}/{pdb_id.lower()}.bcif"


def fetch_error(pdb_id, error, host, timeout=TIMEOUT):
    """
    One sentence saying why entry `pdb_id` could not be fetched from `host`.

    Parameters
    ----------
    pdb_id : str
    error : Exception
        What :func:`urllib.request.urlopen` or reading its response raised.
    host : str
        The server asked.
    timeout : float
        Seconds waited (for the wording of a timeout).
    """
    if isinstance(error, urllib.error.HTTPError):
        if error.code == 404:
            return f"no PDB entry {pdb_id}"
        reason = f" {error.reason}" if error.reason else ""
        return f"cannot fetch {pdb_id} from the PDB: {host} answered HTTP {error.code}{reason}"
    reason = error.reason if isinstance(error, urllib.error.URLError) else error
    cannot = f"cannot reach the PDB to fetch {pdb_id}"
    if isinstance(reason, socket.gaierror):
        return f"{cannot}: no network ({host} cannot be resolved)"
    if isinstance(reason, (TimeoutError, socket.timeout)):
        return f"{cannot}: no answer from {host} in {timeout:g} s"
    if isinstance(reason, ConnectionRefusedError):
        return f"{cannot}: {host} refused the connection"
    if isinstance(reason, ssl.SSLCertVerificationError):
        return f"{cannot}: {host}'s certificate cannot be verified"
    if isinstance(reason, OSError) and reason.errno in (errno.ENETUNREACH, errno.EHOSTUNREACH,
                                                         errno.ENETDOWN):
        return f"{cannot}: no network (no route to {host})"
    if isinstance(reason, (ConnectionError, OSError)) and getattr(reason, "strerror", None):
        return f"{cannot}: {reason.strerror.lower()} ({host})"
    return f"{cannot}: {reason}"


def _ssl_context():
    """Certificates from certifi (bundled with the extension for requests) where it is
    installed, else the system's: Blender's own Python may not find the system's."""
    try:
        import certifi
    except ImportError:
        return ssl.create_default_context()
    return ssl.create_default_context(cafile=certifi.where())


class FetchJob:
    """
    The download of one PDB entry, in a thread.

    Call :meth:`poll` now and then (it never blocks), or :meth:`wait`. States:
    ``"running"``, ``"done"`` (the file is at :attr:`target`), ``"failed"`` (see
    :attr:`error`, one line) and ``"cancelled"``; in no state but ``"done"`` is anything
    left under :attr:`target` by this job.

    Parameters
    ----------
    pdb_id : str
        A checked ID (:func:`check_pdb_id`).
    target : str or Path
        Where the file goes (:func:`fetch_target`); its folder is made.
    base_url : str
        The server (:data:`RCSB_URL`; a test's local one).
    timeout : float
        Seconds to wait for the connection and for each piece of the download.

    Attributes
    ----------
    received : int
        Bytes downloaded so far.
    total : int or None
        Bytes the server said it would send (None until it answers, or if it does not say).
    stage : str
        What it is doing, for a status line.
    fraction : float or None
        ``received / total`` (None without a total).
    """

    def __init__(self, pdb_id, target, base_url=RCSB_URL, timeout=TIMEOUT):
        self.pdb_id = pdb_id
        self.target = Path(target)
        self.url = pdb_url(pdb_id, base_url)
        self.host = urlsplit(self.url).hostname or self.url
        self.timeout = timeout
        self.state = "running"
        self.error = None
        self.received = 0
        self.total = None
        self._lock = threading.Lock()
        self._cancelled = threading.Event()
        self.target.parent.mkdir(parents=True, exist_ok=True)
        self._thread = threading.Thread(target=self._run, daemon=True,
                                        name=f"molod fetch {pdb_id}")
        self._thread.start()

    @property
    def stage(self):
        if self.total is None and not self.received:
            return f"connecting to {self.host}"
        if self.total is None:
            return f"downloading {self.received / 1e6:.1f} MB"
        return f"downloading {self.received / 1e6:.1f} of {self.total / 1e6:.1f} MB"

    @property
    def fraction(self):
        if self.state == "done":
            return 1.0
        if not self.total:
            return None
        return min(self.received / self.total, 1.0)

    def poll(self):
        """The state; never blocks."""
        return self.state

    def wait(self):
        """Block until the download ends (scripts and background mode); returns the state."""
        self._thread.join()
        return self.state

    def cancel(self):
        """Stop the download; nothing is written (the download's thread removes its temporary
        file as soon as its read returns: within one piece, or `timeout` on a stalled
        link)."""
        with self._lock:
            if self.state != "running":
                return
            self._cancelled.set()
            self.state = "cancelled"
        self._thread.join(1.0)

    def _run(self):
        part = None
        try:
            request = urllib.request.Request(self.url, headers={"User-Agent": "molod"})
            try:
                response = urllib.request.urlopen(request, timeout=self.timeout,
                                                  context=_ssl_context())
            except (OSError, http.client.HTTPException) as error:  # URLError is an OSError
                if isinstance(error, urllib.error.HTTPError):
                    error.close()  # it holds the refusal's body
                return self._fail(fetch_error(self.pdb_id, error, self.host, self.timeout))
            with response:
                length = response.headers.get("Content-Length")
                self.total = int(length) if length and length.isdigit() else None
                handle, part = tempfile.mkstemp(prefix=f".{self.target.name}.",
                                                suffix=".part", dir=self.target.parent)
                with os.fdopen(handle, "wb") as file:
                    while not self._cancelled.is_set():
                        try:
                            chunk = response.read1(_CHUNK)
                        except (OSError, http.client.HTTPException) as error:
                            return self._fail(self._broke_off(error))
                        if not chunk:
                            break
                        file.write(chunk)
                        self.received += len(chunk)
            if self._cancelled.is_set():
                return
            if self.total is not None and self.received < self.total:
                return self._fail(self._broke_off(None))
            if not self.received:
                return self._fail(f"the PDB sent an empty file for {self.pdb_id}")
            with self._lock:
                if self.state == "running":
                    os.replace(part, self.target)
                    part = None
                    self.state = "done"
        except OSError as error:  # writing the file
            self._fail(f"cannot write {self.target}: {error.strerror or error}")
        finally:
            if part is not None:
                try:
                    os.remove(part)
                except OSError:
                    pass

    def _broke_off(self, error):
        if isinstance(error, (TimeoutError, socket.timeout)):
            return fetch_error(self.pdb_id, error, self.host, self.timeout)
        got = f"{self.received / 1e6:.1f}"
        of = f" of {self.total / 1e6:.1f}" if self.total is not None else ""
        return (f"cannot fetch {self.pdb_id} from the PDB: the download from {self.host} broke "
                f"off after {got}{of} MB")

    def _fail(self, message):
        with self._lock:
            if self.state == "running":
                self.state, self.error = "failed", message
