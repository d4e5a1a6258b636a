"""The C twin of the numba fused kernels (csrc/): compiled once per machine, loaded with ctypes.

The same forward arithmetic as fused_lif's numba kernels (bit-identical rates and membranes,
checked by the tests); PPO training with them ran 1.57x faster here (11,623 vs 7,412 env-steps/s
in one window), because GCC's vector types keep a row's currents and gradients in registers.
The record keeps layers 2 and 3 only: the backward recomputes layer 1 from its held current.
The library is built on first use with the system C compiler into a cache keyed by the sources,
flags and CPU; without a compiler, `available()` is False and fused_lif keeps its numba kernels.

Rows are split over a small thread pool (ctypes releases the GIL during a call)."""

from __future__ import annotations

import ctypes
import subprocess
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache
from pathlib import Path

import numpy as np

from snncompile.cbuild import build_library, compiler

SOURCES = Path(__file__).parent / "csrc"
# The forward must round like the reference: no contraction into fused multiply-adds.
FLAGS = {"lif_forward.c": ["-ffp-contract=off"],
         "lif_backward.c": ["-ffp-contract=fast", "-ffast-math", "-mrecip"]}
COMMON_FLAGS = ["-O3", "-march=native", "-fPIC", "-std=gnu11"]
_ROWS_PER_THREAD = 512  # below this a batch runs in the calling thread (pool hand-off costs)

_FLOAT_P = ctypes.c_void_p


class LifParams(ctypes.Structure):
    """csrc/lif_common.h's lif_params: a forward's timesteps and neuron constants."""

    _fields_ = [("cycles", ctypes.c_int), ("timesteps", ctypes.c_int), ("delay", ctypes.c_int),
                ("zero_reset", ctypes.c_int), ("beta", ctypes.c_float),
                ("thr", ctypes.c_float)]


def _build() -> Path:
    """Compile the kernels (if this machine has not yet) and return the library's path."""
    return build_library("lif", {SOURCES / name: flags for name, flags in FLAGS.items()},
                         COMMON_FLAGS, headers=sorted(SOURCES.glob("*.h")))


@lru_cache(maxsize=1)
def _library():
    """The loaded library, or the one-line reason it is not available."""
    if compiler() is None:
        return "no C compiler (set CC or install gcc)"
    try:
        lib = ctypes.CDLL(str(_build()))
    except subprocess.CalledProcessError as err:
        first = (err.stderr or "").strip().splitlines()
        return f"{compiler()} failed: {first[0] if first else err}"
    except OSError as err:
        return f"cannot build or load the C kernels: {err}"
    lib.lif_forward.argtypes = [ctypes.c_int, ctypes.POINTER(LifParams)] + [_FLOAT_P] * 8
    lib.lif_backward.argtypes = [ctypes.c_int, ctypes.POINTER(LifParams)] + [_FLOAT_P] * 11
    return lib


def available() -> bool:
    return not isinstance(_library(), str)


def unavailable_reason() -> str | None:
    lib = _library()
    return lib if isinstance(lib, str) else None


@lru_cache(maxsize=4)
def _pool(threads: int) -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=threads, thread_name_prefix="snncompile-lif")


def _chunks(n_rows: int, threads: int) -> list[tuple[int, int]]:
    parts = max(1, min(threads, n_rows // _ROWS_PER_THREAD))
    return [(n_rows * p // parts, n_rows * (p + 1) // parts) for p in range(parts)]


def _run(tasks: list, threads: int, rows: int) -> None:
    """Run the tasks, on the pool only when the batch is worth the hand-off (measured: waking a
    worker costs about 0.3 ms, a PPO rollout step's 200 rows take about as long)."""
    if threads == 1 or len(tasks) == 1 or rows < 2 * _ROWS_PER_THREAD:
        for task in tasks:
            task()
        return
    for future in [_pool(threads).submit(task) for task in tasks]:
        future.result()


def _ptr(array: np.ndarray, offset_rows: int = 0) -> int:
    return array.ctypes.data + offset_rows * array.strides[0]


RECORDED_LAYERS = 2  # layers 2 and 3; the backward recomputes layer 1 from its current


def forward(i1, w2t, b2, w3t, b3, params: LifParams, rates, totals, record, threads):
    """As fused_lif.fused_forward, but record is (A, B, 2, T, N) (or empty): layers 2 and 3;
    totals (A, B, 3) or None."""
    lib, keep = _library(), record.shape[0] > 0
    tasks = []
    for a in range(i1.shape[0]):
        for lo, hi in _chunks(i1.shape[1], threads):
            tasks.append(lambda a=a, lo=lo, hi=hi: lib.lif_forward(
                hi - lo, ctypes.byref(params), _ptr(i1[a], lo), _ptr(w2t[a]), _ptr(b2[a]),
                _ptr(w3t[a]), _ptr(b3[a]), _ptr(rates[a], lo),
                _ptr(totals[a], lo) if totals is not None else None,
                _ptr(record[a], lo) if keep else None))
    _run(tasks, threads, i1.shape[0] * i1.shape[1])


def backward(record, i1, w2, w3, params: LifParams, grad_rates, grad_totals, threads):
    """Gradients from a recorded forward and its layer-1 currents i1 (A, B, N): (dW2^T, db2,
    dW3^T, db3) each (A, ...), summed over rows, and dL/dI1 (A, B, N). w2, w3 (A, N, N) as
    nn.Linear stores them; grad_totals (A, B, 3), the spike totals' gradients, or None."""
    lib = _library()
    n_net, n_obs, n = grad_rates.shape
    chunks = _chunks(n_obs, threads)
    # each task accumulates into its own slice of these; the chunks are summed at the end
    gw2t, gw3t = (np.zeros((len(chunks), n_net, n, n), dtype=np.float32) for _ in range(2))
    gb2, gb3 = (np.zeros((len(chunks), n_net, n), dtype=np.float32) for _ in range(2))
    grad_i1 = np.empty((n_net, n_obs, n), dtype=np.float32)
    tasks = []
    for c, (lo, hi) in enumerate(chunks):
        for a in range(n_net):
            tasks.append(lambda c=c, a=a, lo=lo, hi=hi: lib.lif_backward(
                hi - lo, ctypes.byref(params), _ptr(record[a], lo), _ptr(i1[a], lo),
                _ptr(w2[a]), _ptr(w3[a]), _ptr(grad_rates[a], lo),
                _ptr(grad_totals[a], lo) if grad_totals is not None else None,
                _ptr(gw2t[c, a]), _ptr(gb2[c, a]), _ptr(gw3t[c, a]), _ptr(gb3[c, a]),
                _ptr(grad_i1[a], lo)))
    _run(tasks, threads, n_net * n_obs)
    return gw2t.sum(0), gb2.sum(0), gw3t.sum(0), gb3.sum(0), grad_i1
