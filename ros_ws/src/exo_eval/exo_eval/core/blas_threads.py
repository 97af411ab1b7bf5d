"""Hold numpy's OpenBLAS to a number of threads for a block of code (Linux).

The evaluation's matrix products are small (a trial's (N, 33) x (33, 64) layers), where
OpenBLAS's default of a thread per core costs more than it gains and contends with other
processes (2.6x less evaluation per CPU second measured on a shared 2-core machine).
:func:`limited` sets the thread count of the OpenBLAS that numpy loaded through its own
``*_set_num_threads`` symbol and restores it afterwards; when no OpenBLAS is found (another
BLAS, another platform) it does nothing. The evaluation always runs under it, so its numbers
never depend on how many cores a machine has.
"""

from __future__ import annotations

import contextlib
import ctypes
from typing import Iterator

#: Symbol prefixes of OpenBLAS builds: plain, numpy's 64-bit-integer wheel build, 64-bit suffix.
_SYMBOLS = (('openblas_get_num_threads', 'openblas_set_num_threads'),
            ('scipy_openblas_get_num_threads64_', 'scipy_openblas_set_num_threads64_'),
            ('openblas_get_num_threads64_', 'openblas_set_num_threads64_'))
_controls: list | None = None


def _find_controls() -> list:
    """(get, set) ctypes functions of every OpenBLAS mapped into this process."""
    import numpy  # noqa: F401  (loads numpy's OpenBLAS, so that it is mapped)
    paths = []
    try:
        with open('/proc/self/maps', encoding='utf-8', errors='replace') as maps:
            for line in maps:
                fields = line.split(maxsplit=5)  # address perms offset dev inode path
                path = fields[5].strip() if len(fields) == 6 else ''
                if 'openblas' in path.lower() and path not in paths:
                    paths.append(path)
    except OSError:
        return []
    controls = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get_name, set_name in _SYMBOLS:
            if hasattr(lib, get_name) and hasattr(lib, set_name):
                get, set_ = getattr(lib, get_name), getattr(lib, set_name)
                get.restype, get.argtypes = ctypes.c_int, []
                set_.restype, set_.argtypes = None, [ctypes.c_int]
                controls.append((get, set_))
                break
    return controls


@contextlib.contextmanager
def limited(n_threads: int = 1) -> Iterator[None]:
    """Run the block with numpy's OpenBLAS on ``n_threads`` threads, then restore them."""
    global _controls
    if _controls is None:
        _controls = _find_controls()
    before = [get() for get, _ in _controls]
    for _, set_ in _controls:
        set_(n_threads)
    try:
        yield
    finally:
        for (_, set_), n in zip(_controls, before):
            set_(n)
