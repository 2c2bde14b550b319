"""Shared timing helpers of the benchmarks: wall clock and process CPU time per call."""
import os
import statistics
import time


def median_seconds(fn, repeats, clock=time.perf_counter):
    """Return the median time of ``fn()`` over ``repeats`` calls on ``clock``."""
    times = []
    for _ in range(repeats):
        start = clock()
        fn()
        times.append(clock() - start)
    return statistics.median(times)


def cpu_seconds(fn, repeats):
    """Return the median process CPU time of ``fn()`` (all threads) over ``repeats`` calls."""
    return median_seconds(fn, repeats, time.process_time)


def timed(fn, items):
    """
    Return (median wall s, mean CPU s, results) of ``fn(item)`` over ``items``.

    CPU time is the process's (time.process_time), whose clock is too coarse for a median
    of one short call; under load it stays near the idle cost while wall clock grows.
    """
    times, out = [], []
    cpu = time.process_time()
    for item in items:
        start = time.perf_counter()
        out.append(fn(item))
        times.append(time.perf_counter() - start)
    cpu = (time.process_time() - cpu) / max(1, len(out))
    return statistics.median(times), cpu, out


def load_line():
    """Return the load averages as a short phrase."""
    one, five, fifteen = os.getloadavg()
    return f'load average {one:.1f} / {five:.1f} / {fifteen:.1f} (1 / 5 / 15 min)'
