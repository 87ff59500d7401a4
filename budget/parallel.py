"""Independent analyses on every core, results in the order of their inputs.

``ordered_map(function, items)`` is ``[function(item) for item in items]`` run in a process
pool of one worker per core available to this process (``BUDGET_WORKERS`` sets another
number; 1 runs serially in this process). The result is the same list as the serial run, in the same
order, so everything printed from it is identical. A ``BudgetError`` in a worker is raised
here as a ``BudgetError`` with the same one-line message (the first in input order).
"""

from __future__ import annotations

import gc
import importlib
import multiprocessing
import os
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor

from budget.errors import BudgetError

WORKERS_VARIABLE = "BUDGET_WORKERS"
"""Environment variable setting the number of worker processes (a positive integer)."""


def workers(count: int) -> int:
    """How many processes to use for ``count`` independent items."""
    text = os.environ.get(WORKERS_VARIABLE, "").strip()
    if hasattr(os, "sched_getaffinity"):
        available = len(os.sched_getaffinity(0))
    else:
        available = os.cpu_count() or 1
    if text:
        if not text.isdigit() or int(text) < 1:
            raise BudgetError(f'{WORKERS_VARIABLE}: "{text}" is not a number of processes; '
                              "expected a positive integer such as 2")
        available = int(text)
    return max(1, min(available, count))


def _fork_context():
    """Fork where there is one (workers start at once, with what is imported); else None."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork") if "fork" in methods else None


def _guarded(function: Callable, item):
    """function(item), or the message of the BudgetError it raised (exceptions with their
    own constructor do not always survive the trip between processes)."""
    try:
        return True, function(item)
    except BudgetError as error:
        return False, str(error)


def ordered_map(function: Callable, items: Iterable) -> list:
    """[function(item) for item in items], on every core; ``function`` must be picklable (a
    module-level function or a partial of one) and so must the items and results."""
    return StartedMap(function, items).result()


class StartedMap:
    """:func:`ordered_map` begun now: the workers start at once and ``result()`` waits for the
    list, so that this process can do other work (import a library, say) meanwhile. With one
    worker the items are mapped here, in ``result()``."""

    def __init__(self, function: Callable, items: Iterable):
        self.function, self.items = function, list(items)
        count = workers(len(self.items))
        self.pool = self.futures = None
        if count > 1:
            self.pool = ProcessPoolExecutor(count, mp_context=_fork_context())
            self.futures = [self.pool.submit(_guarded, function, item) for item in self.items]

    def result(self) -> list:
        if self.pool is None:
            return [self.function(item) for item in self.items]
        try:
            outcomes = [future.result() for future in self.futures]
        finally:
            self.pool.shutdown(wait=True, cancel_futures=True)
        for fine, value in outcomes:
            if not fine:
                raise BudgetError(value)
        return [value for _, value in outcomes]


def _resolve(target: str) -> Callable:
    """``"package.module:function"`` -> the function, the module imported here."""
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


def _serve(connection, modules: tuple[str, ...]) -> None:
    """The helper process: import ``modules``, then run the one call it is sent, if any."""
    gc.disable()         # imports make no garbage worth a collection, only objects that live
    for module in modules:                                   # as long as the process: these
        importlib.import_module(module)                      # are moved out of the collector's
    gc.freeze()                                              # view before it starts again
    gc.enable()
    try:
        target, args = connection.recv()
    except EOFError:                     # the caller finished (or failed) without calling
        return
    try:
        outcome = ("value", _resolve(target)(*args))
    except BudgetError as error:
        outcome = ("budget", str(error))
    except Exception:  # noqa: BLE001 - a bug: its traceback goes to the caller
        outcome = ("bug", traceback.format_exc())
    connection.send(outcome)


class Helper:
    """One process, started now, that imports ``modules`` while this one goes on (say, with
    an analysis), and then runs ``call("module:function", *args)``: the function named by its
    module, so that this process need not import it. Without ``fork`` (or with
    ``BUDGET_WORKERS=1``) the call runs here, the same call with the same result.

    Use as a context manager: the process ends with the block, at once if the block failed.
    """

    def __init__(self, modules: Iterable[str]):
        self.process = None
        context = _fork_context()
        if context is not None and workers(2) > 1:
            self.connection, theirs = context.Pipe()
            self.process = context.Process(target=_serve, args=(theirs, tuple(modules)))
            self.process.start()         # not a daemon: it may start a pool of its own
            theirs.close()

    def call(self, target: str, *args):
        """``function(*args)`` in the helper (arguments and result picklable). A BudgetError
        there is raised here with its one-line message; any other exception as a
        RuntimeError carrying the helper's traceback."""
        if self.process is None:
            return _resolve(target)(*args)
        self.connection.send((target, args))
        kind, value = self.connection.recv()
        if kind == "budget":
            raise BudgetError(value)
        if kind == "bug":
            raise RuntimeError(f"in the helper process:\n{value}")
        return value

    def __enter__(self):
        return self

    def __exit__(self, kind, error, trace):
        if self.process is not None:
            self.connection.close()
            if kind is not None:
                self.process.terminate()
            self.process.join()
        return False
