"""BLAS held to one thread in every process the tool starts, unless the user asks for more.

The error models have 9 to about 40 states: BLAS threads buy nothing for matrices that small and
cost a great deal when another process keeps a core busy (a CI runner with two jobs, the pool of
``budget check``), each thread then waiting for the other. numpy and scipy ship an OpenBLAS each,
loaded when each is first imported, so the limit is set where both read it: in the environment,
before either loads. Importing ``budget`` does that (its workers inherit the environment);
:func:`hold_loaded` then also reaches the libraries a host program had loaded before it.

The variables are written whatever they held: a program that imports ``budget`` runs its own
later BLAS and OpenMP libraries on that count too. ``BUDGET_BLAS_THREADS=N`` chooses N threads
instead (large problems on an idle machine).
"""

from __future__ import annotations

import os
import sys

VARIABLE = "BUDGET_BLAS_THREADS"
"""Environment variable: BLAS threads per process (a positive integer, default 1)."""

LIBRARY_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                     "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")
"""What OpenBLAS (numpy's and scipy's), OpenMP builds, MKL, BLIS and Accelerate read at load."""

_LOADED_FIRST = any(name in sys.modules for name in ("numpy", "scipy"))
"""Whether numpy or scipy was imported before ``budget``, so that its BLAS read the old value."""


def threads() -> int:
    """The BLAS threads asked for: ``BUDGET_BLAS_THREADS``, else 1; raises ValueError when it is
    set to anything but a positive integer."""
    text = os.environ.get(VARIABLE, "").strip()
    if not text:
        return 1
    if not text.isdecimal() or not text.isascii() or int(text) < 1:
        raise ValueError(f'{VARIABLE}: "{text}" is not a number of threads; expected a positive '
                         "integer such as 1")
    return int(text)


def set_environment() -> None:
    """Write the thread count into the variables BLAS libraries read when they load (for this
    process's later imports and every process it starts). A bad ``BUDGET_BLAS_THREADS`` sets 1
    here and is reported by :func:`hold_loaded`."""
    try:
        count = threads()
    except ValueError:
        count = 1
    for name in LIBRARY_VARIABLES:
        os.environ[name] = str(count)


def hold_loaded() -> None:
    """Hold every BLAS this process has loaded to the asked-for threads, for good: nothing to do
    when ``budget`` was imported first (the environment did it), else threadpoolctl's limit on
    the libraries a host program loaded before. Raises ValueError on a bad
    ``BUDGET_BLAS_THREADS``."""
    count = threads()
    if _LOADED_FIRST:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=count, user_api="blas")
