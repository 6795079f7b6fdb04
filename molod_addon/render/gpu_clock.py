"""
How much of a frame's CPU time is molod's own: the time spent inside the ``gpu`` calls that
draw, upload, clear and read back is counted here, and so are the readbacks the CPU waits for.

A frame's ``plan_ms`` (:class:`~..core.frame.FrameStats`) is the CPU time of the thread that
draws (``time.thread_time``: not the wall time, which other processes on a shared machine
stretch) from its camera to its last draw submitted, less :attr:`GpuClock.seconds`, the same
thread's CPU time inside those calls. With a real GPU those calls return at once (they queue
commands; a readback waits); with Mesa's llvmpipe they run the GPU's work on the CPU, so
taking them out is what makes ``plan_ms`` measure the same thing on both: the frame rate's
ceiling set by the CPU, whatever the GPU. State and uniform calls stay in ``plan_ms`` (they
cost about as much on a driver as here).
"""

import time

__all__ = ["GpuClock", "CLOCK"]


class GpuClock:
    """
    Attributes
    ----------
    seconds : float
        CPU time of this thread inside the calls timed since :meth:`reset`, s.
    waits : int
        Readbacks since :meth:`reset` that waited for the GPU (see :meth:`readback`).
    """

    def __init__(self):
        self.reset()

    def reset(self):
        self.seconds = 0.0
        self.waits = 0

    def call(self):
        """Time a call that draws, uploads or clears (the GPU's work, or queueing it): a
        context manager."""
        return _Timed(self)

    def readback(self):
        """Time a readback and count it as a wait: the CPU stops until the GPU has drawn
        everything the read depends on."""
        self.waits += 1
        return _Timed(self)


class _Timed:
    """The CPU time of this thread inside a ``with`` block, added to `clock` (a class, not a
    generator: it times every draw of a frame, thousands in a crowd)."""

    __slots__ = ("clock", "started")

    def __init__(self, clock):
        self.clock = clock

    def __enter__(self):
        self.started = time.thread_time()

    def __exit__(self, *exception):
        self.clock.seconds += time.thread_time() - self.started
        return False


#: The clock of this process' frames (one GPU context draws at a time).
CLOCK = GpuClock()
