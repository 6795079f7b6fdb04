"""
Clustering a build's pages on a ``dask.distributed`` cluster (``build --scheduler``).

Pages are independent, so clustering them is a bag of tasks: each task gets one page's atoms
(positions and radii as numpy arrays, the method and the radius rule) and returns the page's
levels packed as they are stored (:func:`.lodparts.pack_page`, the function the local workers
run), so the client writes the same file as a local build, byte for byte. Workers need the
same numpy and fastcluster as the client and this package importable (``preprocess``, pure
Python), and so does the scheduler, which unpickles the tasks (numpy and ``preprocess``);
they never read a structure file or write the ``.lod``: the client writes it once, after
every page came back (atomically, as a local build does). The client keeps
:data:`PAGES_PER_WORKER` pages per worker in flight, so that neither it nor the scheduler
holds more than a few pages' atoms at a time (an out-of-core build reads them from its
files as it sends them).

``"local"`` starts a ``LocalCluster`` of ``jobs`` single-threaded worker processes on this
machine, closed at the end of the build whatever ends it; an address
(``tcp://HOST:PORT``) uses a cluster the user started with ``dask scheduler`` and
``dask worker``. Before anything is read, the build checks that the scheduler answers and has
a worker (:func:`check_scheduler`), and again when it sends the pages.

A worker that dies takes its tasks with it; the scheduler runs them again on the others
(Dask's default, up to ``distributed.scheduler.allowed-failures`` = 3 deaths per task), so
no page is lost. A task that kills more workers than that, or a scheduler that goes away,
fails the build with one line (:class:`SchedulerError`) and nothing is written.

dask is imported here only, and this module only when a scheduler is asked for, so that the
add-on and the plain build never need it.
"""

import itertools
import logging
import sys
import uuid
from concurrent.futures import CancelledError
from contextlib import ExitStack

from .errors import InputError
from .lodparts import pack_page

try:
    from distributed import Client, KilledWorker, LocalCluster, as_completed
    from distributed.comm import CommClosedError
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.utils import silence_logging_cmgr
except ImportError as error:  # one line, as every error of the command line
    raise InputError(f"--scheduler needs dask and distributed, which {sys.executable} cannot "
                     f"import ({error}): pip install dask distributed, or build without "
                     "--scheduler") from None

__all__ = ["CONNECT_TIMEOUT", "WORKER_TIMEOUT", "PAGES_PER_WORKER", "SchedulerError", "check_scheduler",
           "cluster_pages_on_dask"]

#: Seconds to wait for the scheduler of ``--scheduler ADDRESS`` to answer.
CONNECT_TIMEOUT = 5
#: Seconds to wait for a first worker to join a scheduler that has none.
WORKER_TIMEOUT = 30
#: Pages in flight per worker of the cluster: enough that no worker waits for the client,
#: few enough that the pages' atoms in flight stay small.
PAGES_PER_WORKER = 4


class SchedulerError(InputError):
    """A Dask scheduler that cannot be reached, or a cluster that lost pages."""


def cluster_pages_on_dask(pages, schedule, method, radius_rule, scheduler, jobs, report):
    """
    Cluster every page on Dask, yielding ``(index, packed levels)`` as each page comes back.

    Parameters
    ----------
    pages : object
        Gives page `i`'s atoms as ``pages.page_atoms(i)``: positions (float32, (k, 3), Å)
        and radii (float32, (k,), Å) (:class:`.inmemory.PagesInMemory`,
        :class:`.outofcore.PagedAtoms`).
    schedule : ndarray, dtype=int, shape=(pages,)
        Page indices in the order to run them (largest first, so that no worker is left
        with a large page at the end).
    method, radius_rule : str
        As for :func:`.levels.page_levels`.
    scheduler : str
        ``"local"`` or the address of a running scheduler (``tcp://HOST:PORT``).
    jobs : int
        Workers of the ``LocalCluster`` for ``"local"``; unused for an address.
    report : callable
        Called as ``report("clustering pages", done, pages)`` as each page comes back.

    Yields
    ------
    index : int
    levels : dict
        :func:`.lodparts.pack_page` of page `index`.

    Raises
    ------
    SchedulerError
        The scheduler cannot be reached within :data:`CONNECT_TIMEOUT` s, no worker joined
        it within :data:`WORKER_TIMEOUT` s, or pages were lost (see the module docstring).
    """
    n_pages = len(schedule)
    with ExitStack() as stack:  # closes the client and a LocalCluster, also on Ctrl-C
        # Dask's own loggers in this process stay quiet (a lost scheduler is logged before it
        # is raised): the build's progress and its one-line errors are what go to stderr.
        stack.enter_context(silence_logging_cmgr(logging.CRITICAL))
        client = _connect(stack, scheduler, min(jobs, n_pages))
        # Unique keys: several builds may share one cluster, and identical pages of two
        # builds must not be taken for one task.
        build = uuid.uuid4().hex
        # A window of pages in flight, refilled as pages come back and widened as workers
        # join: the client and the scheduler hold a few pages' atoms at a time, not the
        # structure's.
        waiting = iter(schedule.tolist())
        page_of = {}
        pending = as_completed(loop=client.loop)

        def fill():
            workers = len(client.scheduler_info()["workers"])
            for index in itertools.islice(waiting, max(PAGES_PER_WORKER * max(workers, 1)
                                                       - len(page_of), 0)):
                future = client.submit(pack_page, *pages.page_atoms(index), method,
                                       radius_rule, key=f"molod-page-{index}-{build}",
                                       pure=False)
                page_of[future.key] = index
                pending.add(future)

        try:
            fill()
            # Results are fetched here, not by as_completed (with_results): a fetch that fails
            # there, as when the scheduler goes away, is logged and its page never arrives.
            for done, future in enumerate(pending, 1):
                result = future.result()
                future.release()  # the result is here now; the cluster may forget it
                index = page_of.pop(future.key)
                fill()
                report("clustering pages", done, n_pages)
                yield index, result
        except KilledWorker:
            raise SchedulerError(
                f"dask scheduler {_name(scheduler, client)}: workers died on one page more "
                "than distributed.scheduler.allowed-failures times; nothing was written"
            ) from None
        except (CancelledError, CommClosedError):  # the client closed, or a fetch failed
            raise SchedulerError(f"dask scheduler {_name(scheduler, client)}: lost the "
                                 "connection to it mid-build; nothing was written") from None
        except Exception as error:
            missing = _import_error(error)
            if missing is None:
                raise  # a page that fails to cluster fails as it would locally
            raise SchedulerError(
                f"dask scheduler {_name(scheduler, client)}: the scheduler or a worker cannot "
                f"import what a page needs ({missing}); start them with molod's preprocess "
                "folder importable (PYTHONPATH) and the same numpy and fastcluster") from None


def check_scheduler(scheduler):
    """
    Connect to the scheduler at address `scheduler` and wait for a worker, then let go:
    what a build does before it reads anything, so that a wrong address or a cluster without
    workers fails in seconds, not after the minutes a large structure takes to read. A
    ``"local"`` cluster is started by the build itself and needs no check.

    Raises
    ------
    SchedulerError
        As :func:`cluster_pages_on_dask` raises it when it connects.
    """
    if scheduler == "local":
        return
    with ExitStack() as stack:
        stack.enter_context(silence_logging_cmgr(logging.CRITICAL))
        _connect(stack, scheduler, 0)


def _import_error(error):
    """The ImportError that `error` is or was raised from (the scheduler wraps one it met
    unpickling a task in a RuntimeError), or None."""
    while error is not None and not isinstance(error, ImportError):
        error = error.__cause__
    return error


def _connect(stack, scheduler, workers):
    """A client of `scheduler` (see :func:`cluster_pages_on_dask`) that `stack` closes, with
    the LocalCluster it started for ``"local"``."""
    if scheduler == "local":
        # The dashboard on a free port (None still binds 8787, and a second build or any
        # other cluster there would make it warn) and no messages from the workers'
        # loggers, not even their heartbeat errors while the cluster closes.
        cluster = stack.enter_context(LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
            silence_logs=logging.CRITICAL))
        return stack.enter_context(Client(cluster, set_as_default=False))
    # Checked before a Client exists (a half-made one complains when it is collected); tcp
    # only, because other protocols need settings (tls: certificates) this build has not.
    try:
        protocol, location = parse_address(scheduler)
        parse_host_port(location)
        if protocol != "tcp":
            raise ValueError(f"protocol {protocol}:// is not supported")
    except ValueError as error:
        raise SchedulerError(f"--scheduler {scheduler}: not 'local' nor a dask scheduler "
                             f"address tcp://HOST:PORT ({error})") from None
    try:
        _check_speaks_dask(scheduler, parse_host_port(location))
        client = stack.enter_context(Client(scheduler, timeout=CONNECT_TIMEOUT,
                                            set_as_default=False))
    except OSError as error:  # refused, timed out, unknown host
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise SchedulerError(f"cannot reach the dask scheduler at {scheduler} "
                             f"within {CONNECT_TIMEOUT} s: {reason}") from None
    # a scheduler without workers would hold the pages forever
    try:
        client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
    except TimeoutError:
        raise SchedulerError(f"the dask scheduler at {scheduler} has no workers: none joined "
                             f"within {WORKER_TIMEOUT} s (start some with: dask worker "
                             f"{scheduler})") from None
    return client


#: The largest first message a dask scheduler sends (its handshake: a few hundred bytes).
_HANDSHAKE_BYTES = 1 << 20


def _check_speaks_dask(scheduler, host_port):
    """
    Refuse an address where something else listens (a web server, a database), before Dask
    talks to it: a dask scheduler sends its handshake as a connection opens, framed by its
    length (8 bytes), where another server sends nothing or its own words, which Dask would
    read as a length of exabytes and wait for, or try to allocate.

    Raises
    ------
    SchedulerError
        Nothing came within :data:`CONNECT_TIMEOUT` s, or a length no handshake has.
    OSError
        The address cannot be reached.
    """
    import socket
    import struct

    with socket.create_connection(host_port, timeout=CONNECT_TIMEOUT) as connection:
        first = b""
        try:
            while len(first) < 8:
                received = connection.recv(8 - len(first))
                if not received:
                    break
                first += received
        except socket.timeout:
            pass
    if len(first) < 8:
        raise SchedulerError(f"{scheduler} answers, but not as a dask scheduler (it sent "
                             f"{'nothing' if not first else f'{len(first)} bytes'} within "
                             f"{CONNECT_TIMEOUT} s)")
    (length,) = struct.unpack("<Q", first)
    if not 0 < length <= _HANDSHAKE_BYTES:
        raise SchedulerError(f"{scheduler} answers in another protocol than a dask "
                             f"scheduler's (it began {first!r})")


def _name(scheduler, client):
    """The scheduler as a message names it: its address, also for ``"local"``."""
    return client.scheduler.address if scheduler == "local" else scheduler
