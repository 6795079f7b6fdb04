"""
Clustering a build's pages, wherever it runs: in this process, in local worker processes
(:mod:`.workers`) or on a Dask cluster (:mod:`.distributed`). Each page is packed by
:func:`.lodparts.pack_page` whichever runs it, so the file is the same byte for byte.

Both builds use it: the in-memory one gives its pages from arrays
(:class:`.inmemory.PagesInMemory`), the out-of-core one from files
(:class:`.outofcore.PagedAtoms`).
"""

from contextlib import closing

import numpy as np

from .lodparts import pack_page
from .workers import supervised_pages

__all__ = ["clustered_pages", "check_scheduler"]

# Inputs of the worker processes, set before they fork so that they share them.
_WORK = {}


def clustered_pages(pages, page_starts, options, report, output):
    """
    Cluster every page, in ``options.jobs`` local processes
    (:func:`.workers.supervised_pages`) or, when ``options.scheduler`` is given, on Dask
    (:mod:`.distributed`), and yield ``(index, packed levels)`` (:func:`.lodparts.pack_page`)
    as each page is done, in no particular order.

    Parameters
    ----------
    pages : object
        Gives page `i`'s atoms as ``pages.page_atoms(i)``: positions (float32, (k, 3), Å)
        and radii (float32, (k,), Å).
    page_starts : ndarray, dtype=int, shape=(pages + 1,)
        The pages' offsets, which order the work.
    options : BuildOptions
        Its method, radius rule, jobs and scheduler.
    report : callable
        ``report(stage, done, total)``.
    output : str or Path
        The file being built, as an error names it.
    """
    n_pages = len(page_starts) - 1
    # Largest pages first keeps both workers busy to the end; results are put back in order.
    schedule = np.argsort(-np.diff(page_starts), kind="stable")
    if options.scheduler is not None:
        # imported only here: the add-on and the plain build never need dask
        from .distributed import cluster_pages_on_dask

        yield from cluster_pages_on_dask(pages, schedule, options.method, options.radius_rule,
                                         options.scheduler, options.jobs, report)
        return
    _WORK.update(pages=pages, method=options.method, radius_rule=options.radius_rule)
    try:
        clustered = (((index, _page_result(index)) for index in schedule)
                     if options.jobs == 1 or n_pages == 1 else
                     supervised_pages(_page_result, schedule.tolist(), options.jobs, output))
        with closing(clustered):
            for done, (index, result) in enumerate(clustered, 1):
                report("clustering pages", done, n_pages)
                yield index, result
    finally:
        _WORK.clear()


def check_scheduler(scheduler):
    """Connect to the Dask `scheduler` (when one is given) before anything is read, which
    may take minutes (:func:`.distributed.check_scheduler`)."""
    if scheduler is not None:
        # imported only here: the add-on and the plain build never need dask
        from .distributed import check_scheduler as connect

        connect(scheduler)


def _page_result(index):
    """The levels of page `index` packed as they are stored, from :data:`_WORK`."""
    position, radius = _WORK["pages"].page_atoms(index)
    return pack_page(position, radius, _WORK["method"], _WORK["radius_rule"])
