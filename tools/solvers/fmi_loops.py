"""The C loops of fmi_loops.c, compiled with the system's cc on first use and kept in a cache
keyed by the source's hash (paths.cache_dir()).

They drive an FmuInstance (fmpy instantiated it and owns it) through the addresses of its FMI
2.0 functions, so a sweep over thousands of FMI calls costs one Python call."""
from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
from ctypes import POINTER, byref, c_char, c_double, c_int, c_longlong, c_uint, c_void_p
from functools import lru_cache
from pathlib import Path

import numpy as np

from fatigue_opt import paths

SOURCE = Path(__file__).with_name("fmi_loops.c")
# no contraction into fused multiply-adds: the communication points must be the Python ones
FLAGS = ["-O2", "-shared", "-fPIC", "-ffp-contract=off", "-fno-fast-math"]

_D = _I = c_void_p  # numpy arrays, by their address (doubles, ints)
_U = POINTER(c_uint)
_SIGNATURES = {
    "forward_sweep": [c_void_p, c_void_p, c_void_p, c_uint, c_int, _D, _D],
    "node_sweep": [c_void_p, c_void_p, c_void_p, c_void_p, c_uint, c_int, _D, _D, _I, c_int, _D, _U, c_int,
                   _D, _D, _D, _I, _D, _D],
    "jacobian_sweep": [c_void_p, c_void_p, c_void_p, c_void_p, c_void_p, c_int, _D, _D, c_int, _D, _U, c_int,
                       _U, c_int, _U, c_int, _D],
    "sample_sweep": [c_void_p, c_void_p, c_void_p, c_void_p, c_uint, c_int, _D, _D, c_int, _U, c_int, _D, _D],
    "costate_sweep": [c_int, c_int, c_int, c_int, _D, _D, _D, _D, _D, c_int, _I, _I, _D, _D, _D, _D, _D],
    "scaled_bounds": [c_int, c_int, c_int, c_int, _D, c_int, _D, c_double, _D],
    "model_jacobians": [c_void_p, POINTER(c_longlong), c_void_p, POINTER(c_longlong), c_int, c_int, _D, _D, c_int, _D,
                        _D, c_int, c_int, c_int, _I, _I, c_int, c_int, _I, _D, _D, _I],
    "casadi_sweep": [c_void_p, POINTER(c_longlong), c_int, _D, _D, c_int, _D, _D, c_int, _D, c_int, _D, c_int],
    "train_gradient": [c_void_p, c_void_p, c_void_p, c_void_p, _U, c_int,  # the instance
                       c_int, _D, c_int, _D, _D, _D, _D, c_int, _D, _D, _D,  # panels, objective, p, tau
                       c_void_p, POINTER(c_longlong), c_void_p, POINTER(c_longlong), c_void_p, POINTER(c_longlong),
                       c_int, c_int, c_int, _I, _I, c_int, c_int, _I, _I, _I, c_int,  # the model
                       c_int, _I, _D, c_int, _D, _I, c_double, c_double,  # events, stiffness
                       _D, _D, _D, _D, _I, _I],  # out
}


def compiled(source: Path, key: str, extra: tuple[str, ...] = ()) -> Path:
    """`source` compiled into a shared library in the cache under `key` (compiled now unless there)."""
    target = paths.cache_dir() / f"{key}.so"
    if not target.is_file():
        target.parent.mkdir(parents=True, exist_ok=True)
        # compile beside the target, then rename: a concurrent process never loads half a file
        with tempfile.TemporaryDirectory(dir=target.parent) as scratch:
            partial = Path(scratch) / target.name
            command = [os.environ.get("CC", "cc"), *FLAGS, *extra, "-o", str(partial), str(source)]
            done = subprocess.run(command, capture_output=True, text=True)
            if done.returncode:
                raise RuntimeError(f"{source}: `{' '.join(command)}` failed:\n{done.stderr}")
            os.replace(partial, target)
    return target


@lru_cache(maxsize=1)
def library() -> ctypes.CDLL:
    """The compiled loops (compiled now if this source has not been)."""
    digest = hashlib.sha256(SOURCE.read_bytes() + " ".join(FLAGS).encode()).hexdigest()[:16]
    lib = ctypes.CDLL(str(compiled(SOURCE, f"fmi_loops-{digest}")))
    for name, argtypes in _SIGNATURES.items():
        function = getattr(lib, name)
        function.argtypes, function.restype = argtypes, c_int
    return lib


class _Address(c_void_p):
    """An array's address that keeps the array alive as long as the argument is (a temporary
    array passed to a C loop lives through the call)."""
    __slots__ = ("array",)


def doubles(a: np.ndarray):
    return _pointer(a, np.float64)


def ints(a: np.ndarray):
    return _pointer(a, np.intc)


def _pointer(a: np.ndarray, dtype):
    """The C loops read arrays as flat, row-major memory: anything else would be read wrong silently."""
    if a.dtype != dtype or not a.flags.c_contiguous:
        raise ValueError(f"a C loop needs a row-major {np.dtype(dtype)} array, not {a.dtype} {a.flags.c_contiguous=}")
    if a.size and a.flags.writeable:  # through the buffer protocol, 3x faster: the reference keeps the array alive
        return byref(c_char.from_buffer(a))
    address = _Address(a.__array_interface__["data"][0])
    address.array = a
    return address
