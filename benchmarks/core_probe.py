"""Whether the two threads of a 2-thread run have a physical core each.

A virtual machine's two vCPUs may be two cores of the host or the two hardware threads
(SMT) of one core, and a host may move them between the two from one minute to the next.
Two loops tell which, on 1 and on 2 threads (each thread doing the same work as the one
thread alone):

- a port-bound loop (independent vector multiply-adds on data in L1), which keeps a core's
  arithmetic units busy: two threads run it 2x as fast as one on two cores, about 1.0-1.3x
  on the two hardware threads of one core;
- a latency-bound loop (one dependent chain), which leaves them idle most of the time: about
  2x in either case.

ipsdem's pair pass is port-bound (the step section of ``archive.md``), LAMMPS's pair loop,
one pair at a time, much less so: a port-bound scaling well below 2 explains a 2-thread
figure of ipsdem's that gains little over its 1-thread one while LAMMPS's 2 ranks still
gain 1.8x.

    python benchmarks/core_probe.py
"""

from __future__ import annotations

import time

import numpy as np
from numba import get_num_threads, njit, prange, set_num_threads


@njit(cache=True, parallel=True, fastmath=True)
def _port_bound(a, reps, nt):
    out = np.zeros(nt)
    for t in prange(nt):
        s = np.zeros(a.shape[0])
        for _ in range(reps):
            for k in range(a.shape[0]):
                s[k] = s[k] * 0.999 + a[k]
        out[t] = s.sum()
    return out


@njit(cache=True, parallel=True)
def _latency_bound(reps, nt):
    out = np.zeros(nt)
    for t in prange(nt):
        x = 1.0
        for _ in range(reps):
            x = x * 0.9999999 + 1e-9
        out[t] = x
    return out


def _scaling(run, tries: int) -> float:
    """Median over ``tries`` of 2 x (time on 1 thread) / (time on 2 threads, same work each)."""
    ratios = []
    for _ in range(tries):
        times = []
        for nt in (1, 2):
            set_num_threads(nt)
            t0 = time.perf_counter()
            run(nt)
            times.append(time.perf_counter() - t0)
        ratios.append(2.0 * times[0] / times[1])
    return float(np.median(ratios))


def core_sharing(tries: int = 3) -> dict:
    """``{"port_bound": x, "latency_bound": y}``: how much faster 2 threads do twice the work
    of 1 (2.0: a core each); ``{}`` where fewer than 2 threads can run."""
    before = get_num_threads()
    try:
        set_num_threads(2)
    except ValueError:
        return {}
    a = np.random.default_rng(0).random(256)
    _port_bound(a, 10, 2)  # compile or load from the cache, outside the timing
    _latency_bound(10, 2)
    try:
        return {"port_bound": _scaling(lambda nt: _port_bound(a, 1_000_000, nt), tries),
                "latency_bound": _scaling(lambda nt: _latency_bound(20_000_000, nt), tries)}
    finally:
        set_num_threads(before)


def describe(probe: dict) -> str:
    if not probe:
        return "2 threads cannot run here"
    port, lat = probe["port_bound"], probe["latency_bound"]
    verdict = ("a core each" if port >= 1.8 else "one core's two hardware threads"
               if port <= 1.35 else "in between: a core shared part of the time")
    return (f"2 threads / 1 thread, same work each: port-bound loop {port:.2f}x, "
            f"latency-bound loop {lat:.2f}x ({verdict}; 2.00x with a core each)")


if __name__ == "__main__":
    print(describe(core_sharing()))
