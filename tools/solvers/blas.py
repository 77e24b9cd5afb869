"""One BLAS thread for the optimizers' small dense algebra: more threads only spin on the other
core (J1's L-BFGS-B: 3x the CPU; a 32-pulse solve: 34 s of CPU in 18 s of wall time), and they
would compete with the pulse starts' processes.

The limit is process-wide (threadpoolctl), so it is counted: the first holder sets it, the last
lifts it. Holders overlap: solves in several threads, and the pulse multi-start, which holds it
for as long as it keeps its start processes (solvers/pulses.py). Nested threadpoolctl limits
instead would record one another's limit as the original, and an overlap could leave BLAS on
one thread for good."""
from __future__ import annotations

import os
import threading
from contextlib import contextmanager
from functools import lru_cache


@lru_cache(maxsize=1)
def _controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()  # it inspects every loaded library (2.5 ms): once per process


class _Limit:
    holders = 0
    limiter = None  # threadpoolctl's, with the original limits
    lock = threading.Lock()


def _new_lock_in_a_forked_child():  # another thread may have held it at the fork
    _Limit.lock = threading.Lock()


os.register_at_fork(after_in_child=_new_lock_in_a_forked_child)


def hold():
    """One more holder of the limit of one BLAS thread: the first sets it. The BLAS libraries
    are those loaded then (numpy's and scipy's: the solvers import scipy.optimize before they
    hold it); one loaded later would keep its threads."""
    with _Limit.lock:
        if _Limit.holders == 0:
            _Limit.limiter = _controller().limit(limits=1, user_api="blas")
        _Limit.holders += 1


def release():
    """One holder fewer: the last restores the limits the first found."""
    with _Limit.lock:
        _Limit.holders -= 1
        if _Limit.holders == 0:
            _Limit.limiter.restore_original_limits()
            _Limit.limiter = None


@contextmanager
def one_blas_thread():
    """A context in which BLAS runs on one thread (hold, then release)."""
    hold()
    try:
        yield
    finally:
        release()
