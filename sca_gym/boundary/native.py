"""The native single-posture Gamma kernel (``_native.c``): its Python entry point, and the
same kernel as functions numba code can call.

The C source is compiled when the package is installed (an optional setuptools extension:
a machine without a C compiler still installs, and Gamma falls back to the numba kernel).
The library is loaded once into the process's symbol table and called by name, not by
address, so numba functions that call it can still be cached on disk.

Arguments are passed as addresses (``arr.ctypes.data``), an ABI match for the C pointers
on every 64-bit platform numba supports.
"""

from __future__ import annotations

import importlib.util
import os

_FUNCTIONS: tuple | None = None
_LOADED = False

#: set to "0" to use the numba kernel even where the native one is built
ENV_SWITCH = "SCA_GYM_NATIVE"


def library_path() -> str | None:
    """The built shared library, or None where it was not built."""
    spec = importlib.util.find_spec("sca_gym.boundary._native")
    return spec.origin if spec is not None and spec.origin else None


def entry():
    """The kernel's Python entry point ``gamma(q, params, ints, grad) -> (Gamma, dGamma/dq
    or None)`` (raises ValueError when q is not finite), or None where it is not built."""
    if os.environ.get(ENV_SWITCH, "1") == "0" or library_path() is None:
        return None
    from . import _native

    return _native.gamma


def kernel(params, ints):
    """The single-posture kernel bound to one packing (``_native.Kernel``): checked and
    its ints copied once, then ``kernel(q, grad) -> (Gamma, dGamma/dq or None)`` runs
    without the per-call checks of :func:`entry`'s function; None where the kernel is
    not built or switched off."""
    if entry() is None:
        return None
    from . import _native

    return _native.Kernel(params, ints)


def cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def rows(params, ints, columns, margin: float, exp_floor: float, threaded: bool):
    """The learned constraint rows at a posture from the native kernel (``_native.Rows``,
    see ``_native_rows.h``), or None where the kernel is not built or switched off:
    ``start(q)`` begins an evaluation (on a worker thread when ``threaded``),
    ``rows(q) -> (C (K, n), d (K,))`` returns it (or evaluates q itself when
    q is not the started posture), with ``C = -dGamma/dq[:, columns]`` (0 on columns
    -1) and ``d = ln(max(Gamma - margin + 1, exp_floor))``, both float64."""
    if entry() is None:
        return None
    from . import _native

    return _native.Rows(params, ints, columns, margin, exp_floor, threaded)


def certifier():
    """The native segment certifier ``certify(q1, q2, params, ints, rows, margin,
    min_length) -> (valid, evaluations)`` (``_native_certify.h``; float64 packed
    weights), or None where the kernel is not built or switched off."""
    if entry() is None:
        return None
    from . import _native

    return _native.certify


def functions() -> tuple | None:
    """``(gamma_f32, gamma_f64)`` as numba external functions, or None where the library
    is missing or switched off with ``SCA_GYM_NATIVE=0``."""
    global _FUNCTIONS, _LOADED
    if os.environ.get(ENV_SWITCH, "1") == "0":
        return None
    if not _LOADED:
        _LOADED = True
        path = library_path()
        if path is None:
            return None
        import llvmlite.binding as llvm
        from numba import types

        llvm.load_library_permanently(path)
        a = types.uintp  # an address
        sig = types.int32(a, a, a, a, a, types.int32)
        _FUNCTIONS = (types.ExternalFunction("sca_gym_gamma_f32", sig),
                      types.ExternalFunction("sca_gym_gamma_f64", sig))
    return _FUNCTIONS
