"""
The local clustering workers: forked processes that the build supervises (``--jobs N``
without ``--scheduler``).

Each worker is forked from the build after the inputs are set (:data:`.clustering._WORK`), so it
shares them and reads each page's atoms itself (an out-of-core build's through ``pread``).
It has a pipe of its own, through which it gets one page index at a time and sends back that
page's result, so the build knows which page each worker holds and results come back one at
a time. Pages go out in the order given (largest first).

The build waits on its workers' pipes and on their processes' sentinels together
(:func:`multiprocessing.connection.wait`), so it never waits on a page that no live worker
holds: a worker that dies (killed, out of memory, crashed) has its page put back at the head
of the queue and a new worker forked in its place, and the file stays the same byte for
byte. A page whose workers die more than :data:`ALLOWED_DEATHS` times (Dask's default for a
task, ``distributed.scheduler.allowed-failures``) fails the build in one line. The wait ends
at once on a signal, so Ctrl-C and SIGTERM stop the build whatever its workers do.
"""

import multiprocessing
import os
import signal
import sys
import warnings
from collections import deque
from multiprocessing.connection import wait

from .errors import InputError

__all__ = ["ALLOWED_DEATHS", "supervised_pages"]

#: Deaths of its workers a page survives (run again each time); one more fails the build.
ALLOWED_DEATHS = 3
#: Seconds a worker told to stop (SIGTERM) has to end before it is killed (SIGKILL).
STOP_TIMEOUT = 5
# What the build handles and its workers must not, until they have said how (_quiet_worker).
_BUILD_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def supervised_pages(run, schedule, jobs, name):
    """
    Run ``run(index)`` for each page index of `schedule` in `jobs` forked workers, and yield
    ``(index, result)`` as each comes back, in no particular order.

    Parameters
    ----------
    run : callable
        Page index -> result (picklable); what inputs it needs it finds in this process's
        memory, which the workers share.
    schedule : sequence of int
        The page indices, in the order to give them out.
    jobs : int
        Workers at a time (at most one per page).
    name : str or Path
        What an error names (the file being built).

    Raises
    ------
    InputError
        The workers holding one page died more than :data:`ALLOWED_DEATHS` times.
    Exception
        What ``run`` raised in a worker, raised here.
    """
    context = multiprocessing.get_context("fork")
    waiting, deaths, n_pages = deque(schedule), {}, len(schedule)
    workers = []
    try:
        while len(workers) < min(jobs, n_pages):
            workers.append(_Worker(context, run, workers))
            workers[-1].give(waiting.popleft())
        while workers:
            ready = set(wait([handle for worker in workers for handle in worker.handles()]))
            for worker in list(workers):
                ended = worker.process.sentinel in ready
                # a result sent just before the worker ended is a result all the same
                message = (worker.receive() if worker.connection in ready
                           or ended and worker.has_message() else None)
                if message is not None:
                    index, (succeeded, value) = worker.task, message
                    if not succeeded:
                        raise value
                    worker.task = None
                    if not ended:  # (one that ended is replaced below)
                        _give_next(worker, waiting, workers)
                    yield index, value
                if ended:
                    workers.remove(worker)
                    worker.close()
                    how = _how_it_ended(worker.process)
                    if worker.task is not None:
                        _count_death(worker.task, how, deaths, waiting, n_pages, name)
                    if waiting:
                        workers.append(_Worker(context, run, workers))
                        workers[-1].give(waiting.popleft())
    finally:
        _stop(workers)


def _give_next(worker, waiting, workers):
    """Give `worker`, which is done with its page, the next one, or stop it if none waits."""
    if waiting:
        worker.give(waiting.popleft())
    else:
        worker.stop()
        workers.remove(worker)


def _count_death(index, how, deaths, waiting, n_pages, name):
    """Put page `index`, whose worker died (`how`), back at the head of `waiting`, or fail
    the build if its workers died too often."""
    deaths[index] = deaths.get(index, 0) + 1
    if deaths[index] > ALLOWED_DEATHS:
        raise InputError(f"{name}: a clustering worker died on page {index} (of {n_pages}) "
                         f"{deaths[index]} times, the last {how}; nothing was written")
    warnings.warn(f"{name}: a clustering worker died on page {index} ({how}); running the "
                  f"page again (death {deaths[index]} of {ALLOWED_DEATHS} allowed)")
    waiting.appendleft(index)  # it was given out before every page still waiting


def _how_it_ended(process):
    """``killed by SIGKILL`` or ``with exit status N``, of a process whose sentinel said
    it ended (reaped here)."""
    process.join(STOP_TIMEOUT)
    code = process.exitcode
    if code is not None and code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:  # a real-time signal, which has no name
            return f"killed by signal {-code}"
    return f"with exit status {code}"


def _stop(workers):
    """Stop `workers`: SIGTERM to all at once, then wait for each, killing what remains."""
    for worker in workers:
        worker.close()
        worker.process.terminate()
    for worker in workers:
        worker.process.join(STOP_TIMEOUT)
        if worker.process.exitcode is None:
            worker.process.kill()
            worker.process.join(STOP_TIMEOUT)


class _Worker:
    """
    A forked worker process (:attr:`process`), the build's end of its pipe
    (:attr:`connection`, None once it reached end of file) and the page it holds
    (:attr:`task`, None when it holds none).

    `others` are the workers already running: the new one closes its copies of their pipes.
    """

    def __init__(self, context, run, others):
        self.connection, child = context.Pipe()
        inherited = [self.connection, *(w.connection for w in others if w.connection)]
        self.process = context.Process(target=_serve, args=(child, run, inherited, os.getpid()),
                                       name="molod clustering worker", daemon=True)
        # The signals stay blocked across the fork until the worker has set how it takes them:
        # a SIGTERM meant for it must end it silently, not run the build's handler.
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, _BUILD_SIGNALS)
        try:
            self.process.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        child.close()
        self.task = None

    def handles(self):
        """What the build waits on: the pipe (while open) and the process's sentinel."""
        return [self.process.sentinel, *([self.connection] if self.connection else [])]

    def give(self, index):
        self.task = index
        try:
            self.connection.send(index)
        except OSError:  # it died already: its sentinel says so, and the page goes back
            pass

    def has_message(self):
        return self.connection is not None and self.connection.poll()

    def receive(self):
        """The worker's ``(succeeded, result or exception)``, or None at end of file (the
        worker ended, or is ending: its sentinel will say)."""
        try:
            return self.connection.recv()
        except (EOFError, OSError):  # OSError: end of file within a message
            self.close()
            return None

    def stop(self):
        self.close()
        _stop([self])

    def close(self):
        if self.connection is not None:
            self.connection.close()
            self.connection = None


def _serve(connection, run, inherited, build):
    """A worker: run the pages it is given, one at a time, until its pipe closes."""
    _quiet_worker(build)
    for other in inherited:
        other.close()
    while True:
        try:
            index = connection.recv()
        except (EOFError, OSError):  # the build closed the pipe, or is gone
            return
        try:
            message = (True, run(index))
        except Exception as error:  # the build raises it, as for a page clustered there
            message = (False, error)
        try:
            connection.send(message)
        except OSError:  # the build is gone
            return


def _quiet_worker(build):
    """A clustering worker ends without a word when the build does: Ctrl-C is the build's to
    handle (it stops the workers), SIGTERM (how the build stops its workers) ends it at once,
    and on Linux it gets SIGTERM when the build (process id `build`) dies, so it never
    outlives a killed build to fail sending its result."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _BUILD_SIGNALS)
    if sys.platform.startswith("linux"):
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
        if os.getppid() != build:  # the build died before the request took hold
            os._exit(0)
