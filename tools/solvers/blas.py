"""One BLAS thread for the optimizers' small dense algebra: more threads only spin on the other
core (J1's L-BFGS-B: 3x the CPU; a 32-pulse solve: 34 s of CPU in 18 s of wall time), and they
would compete with the pulse starts' processes."""
from __future__ import annotations

from functools import lru_cache


@lru_cache(maxsize=1)
def _controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()  # it inspects every loaded library (2.5 ms): once per process


def one_blas_thread():
    """A context in which BLAS runs on one thread: the BLAS libraries loaded at this process's
    first call (numpy's and scipy's: the solvers import scipy.optimize before they call it); one
    loaded later would keep its threads."""
    return _controller().limit(limits=1, user_api="blas")
