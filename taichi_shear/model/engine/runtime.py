"""Taichi start-up: one `ti.init` per process, with the settings the engine relies on.

`arch` is the single switch between backends ("cpu", "cuda", "auto"); a GPU request that
falls back to the CPU is reported, never silent.
"""
from __future__ import annotations

import contextlib
import io
import os
import sys
import warnings

__all__ = ["init_taichi", "active_arch", "import_taichi", "cuda_available"]

_STATE = {"arch": None, "threads": None}


def init_taichi(arch: str = "cpu", threads: int | None = None) -> str:
    """Initialise Taichi once; later calls with the same settings are no-ops.

    Args:
        arch: "cpu", "cuda" or "auto" (CUDA if present, else CPU, with a warning).
        threads: CPU worker threads (default: all cores).
    Returns:
        the arch actually in use ("cpu" or "cuda").
    Raises:
        ValueError: unknown arch; RuntimeError: re-initialising with other settings, or
        arch="cuda" on a machine without CUDA.
    """
    if arch not in ("cpu", "cuda", "auto"):
        raise ValueError(f"arch must be one of cpu, cuda, auto (got {arch!r})")
    if _STATE["arch"] is not None:
        if arch in (_STATE["arch"], "auto") and threads in (None, _STATE["threads"]):
            return _STATE["arch"]
        raise RuntimeError(f"Taichi is already initialised with arch={_STATE['arch']}, "
                           f"threads={_STATE['threads']}; use one setting per process")
    ti = import_taichi()

    kwargs = dict(
        # One replica per thread needs both of these (see engine.py).
        make_cpu_multithreading_loop=False,
        default_fp=ti.f64,
        fast_math=False,
        log_level=ti.WARN,
    )
    if threads:
        kwargs["cpu_max_num_threads"] = int(threads)
    # ti.init prints "[Taichi] Starting on arch=..." to stdout; the arch is reported in
    # provenance instead.
    with contextlib.redirect_stdout(io.StringIO()):
        if arch == "cpu":
            ti.init(arch=ti.cpu, **kwargs)
        else:
            try:
                ti.init(arch=ti.cuda, enable_fallback=False, **kwargs)
            except Exception as err:  # no CUDA driver / device
                if arch == "cuda":
                    raise RuntimeError(f"arch=cuda requested but CUDA is unavailable: {err}") from err
                warnings.warn("arch=auto: no CUDA device, running on the CPU", RuntimeWarning)
                ti.init(arch=ti.cpu, **kwargs)
    used = "cuda" if ti.lang.impl.current_cfg().arch == ti.cuda else "cpu"
    _STATE.update(arch=used, threads=threads)
    return used


def import_taichi():
    """`import taichi` with the environment this package relies on: no version check (no
    network here) and no banner on stdout (stdout belongs to --json output). The package's
    __init__ (model/__init__.py) sets both before any module here can import Taichi."""
    import taichi as ti

    return ti


@contextlib.contextmanager
def _quiet_stderr_fd():
    """Silence file descriptor 2 (Taichi's C++ logger writes there, bypassing sys.stderr)."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def cuda_available() -> bool:
    """Whether Taichi can run on CUDA here (a CUDA build and a loadable driver), without
    initialising Taichi; the probe's "libcuda.so not found" log line is kept off stderr."""
    if _STATE["arch"] is not None:
        return _STATE["arch"] == "cuda" or _probe_cuda()
    return _probe_cuda()


def _probe_cuda() -> bool:
    ti = import_taichi()
    with _quiet_stderr_fd():
        try:
            return bool(ti.lang.misc.is_arch_supported(ti.cuda))
        except Exception:       # any failure of the probe means: not usable here
            return False


def active_arch():
    """The arch Taichi was initialised with, or None before init_taichi."""
    return _STATE["arch"]
