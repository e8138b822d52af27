"""Three stages over a stream of items, overlapped in threads, in order, with bounded queues between them.

:func:`run_overlapped` runs a source (a generator function) in one thread, the middle stage on each item in the
calling thread and the sink stage on each of its results in a third thread; at most ``depth`` items wait
between two stages, so memory stays bounded and a slow stage holds the others back. The source starts an item
only when the middle stage has taken one of those it made: it works on item t+1 while the middle stage works on
item t, but items do not queue up behind a slow middle stage (an item's latency stays about the sum of the
stages' times, not a queue's length more). Order is kept (one thread per stage). The threads only win where the
heavy work releases the GIL (image decoding and encoding with OpenCV, ONNX Runtime, TFLite, mediapipe, most numpy
kernels).

The middle stage is two calls per item: ``start(item)`` (which may hand the item's heavy work to threads of the
caller's own and return at once) and ``finish(started)`` (which waits for that work and completes the result).
With ``lookahead`` k, items t+1 … t+k are started before item t is finished, so the work of k + 1 items overlaps:
a thread that is done with item t's share takes up item t+1's instead of waiting for the slowest share of item t.
Items are still started in order and finished in order.

While it runs, the interpreter's GIL switch interval is ``switch_interval_s`` (1 ms; CPython's default is 5 ms): a
stage coming back from native code (a model's forward pass) waits up to that long for the GIL while another stage
runs Python, and in a pipelined frame of a few tens of ms that happens several times; the setting is restored after.

Stopping: the first exception in any stage — or a KeyboardInterrupt (Ctrl-C) in the calling thread — stops every
stage at its next item, the threads are joined, and that exception is raised in the calling thread. Nothing is
left running and no stage waits forever on a queue.
"""

from __future__ import annotations

import contextlib
import queue
import sys
import threading
from collections import deque
from collections.abc import Callable, Iterator
from typing import TypeVar

Item = TypeVar("Item")
Started = TypeVar("Started")
Result = TypeVar("Result")

POLL_S = 0.05
"""How often a stage blocked on a queue looks whether the run was stopped, s."""

_END = object()


class _Stopped(Exception):
    """The run was stopped elsewhere: leave quietly (the stage that failed reports)."""


class _Channel:
    """A bounded FIFO between two stages that a stop unblocks."""

    def __init__(self, depth: int, stop: threading.Event) -> None:
        self._queue: queue.Queue = queue.Queue(max(1, depth))
        self._stop = stop

    def put(self, item: object) -> None:
        while True:
            if self._stop.is_set():
                raise _Stopped
            try:
                self._queue.put(item, timeout=POLL_S)
                return
            except queue.Full:
                pass

    def get(self) -> object:
        while True:
            try:
                return self._queue.get(timeout=POLL_S)
            except queue.Empty:
                if self._stop.is_set():
                    raise _Stopped from None


def _acquire(semaphore: threading.Semaphore, stop: threading.Event) -> None:
    while not semaphore.acquire(timeout=POLL_S):
        if stop.is_set():
            raise _Stopped


def run_serial(source: Callable[[], Iterator[Item]], start: Callable[[Item], Started], finish: Callable[[Started], Result],
               sink: Callable[[Result], None]) -> None:
    """The same stages, one item at a time, in the calling thread."""
    with contextlib.closing(source()) as items:
        for item in items:
            sink(finish(start(item)))


SWITCH_INTERVAL_S = 0.001
"""The GIL switch interval while stages overlap, s (see the module docstring)."""


def run_overlapped(source: Callable[[], Iterator[Item]], start: Callable[[Item], Started], finish: Callable[[Started], Result],
                   sink: Callable[[Result], None], lookahead: int = 0, depth: int = 1,
                   switch_interval_s: float = SWITCH_INTERVAL_S) -> None:
    """Runs ``source()`` 's items through ``start``, ``finish`` and ``sink`` as the module docstring says
    (``lookahead``: how many more items are started before the oldest started one is finished; 0: one at a time);
    returns when the sink has taken the last result, raises the first error of any stage."""
    if lookahead < 0:
        raise ValueError(f"lookahead: expected >= 0, got {lookahead}")
    interval = sys.getswitchinterval()
    sys.setswitchinterval(switch_interval_s)
    try:
        _run_overlapped(source, start, finish, sink, lookahead, depth)
    finally:
        sys.setswitchinterval(interval)


def _run_overlapped(source: Callable[[], Iterator[Item]], start: Callable[[Item], Started], finish: Callable[[Started], Result],
                    sink: Callable[[Result], None], lookahead: int, depth: int) -> None:
    stop = threading.Event()
    errors: list[BaseException] = []
    to_middle, to_sink = _Channel(depth, stop), _Channel(depth, stop)
    ahead = threading.Semaphore(max(1, depth))  # items the source may have made that the middle stage has not taken

    def produce() -> None:
        with contextlib.closing(source()) as items:  # the source's cleanup runs in its own thread
            while True:
                _acquire(ahead, stop)  # start the next item only when the middle stage took one: no waiting in line
                item = next(items, _END)
                to_middle.put(item)
                if item is _END:
                    return

    def consume() -> None:
        while (result := to_sink.get()) is not _END:
            sink(result)

    def guarded(work: Callable[[], None]) -> Callable[[], None]:
        def run() -> None:
            try:
                work()
            except _Stopped:
                pass
            except BaseException as error:  # noqa: BLE001 - handed to the calling thread
                errors.append(error)
                stop.set()
        return run

    threads = [threading.Thread(target=guarded(produce), name="detta-source", daemon=True),
               threading.Thread(target=guarded(consume), name="detta-sinks", daemon=True)]
    for thread in threads:
        thread.start()
    try:
        started: deque = deque()  # items started, not finished yet, oldest first
        while (item := to_middle.get()) is not _END:
            ahead.release()
            started.append(start(item))
            if len(started) > lookahead:
                to_sink.put(finish(started.popleft()))
        while started:
            to_sink.put(finish(started.popleft()))
        to_sink.put(_END)
        while threads[1].is_alive():
            threads[1].join(POLL_S)
    except _Stopped:
        pass
    except BaseException as error:
        errors.insert(0, error)  # the calling thread's own error (or Ctrl-C) comes first
    finally:
        stop.set()
        for thread in threads:
            thread.join()
    if errors:
        raise errors[0]
