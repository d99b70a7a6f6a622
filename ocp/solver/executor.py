"""Independent tasks run in this process, in local worker processes, or on a Dask cluster.

:func:`run_tasks` is the one place that knows how a sweep's tasks are executed. Multi-start
(:mod:`ocp.solver.multistart`), the studies (:mod:`ocp.tools.studies`) and ``reorient bench`` hand it a
module-level function and a list of argument objects; the results come back in task order
whichever executor ran them, so a sweep's numbers depend on its seeds only:

* ``jobs == 1`` and no scheduler: a plain loop in this process;
* ``jobs > 1``: a :class:`concurrent.futures.ProcessPoolExecutor` with ``jobs`` processes;
* ``scheduler="tcp://HOST:PORT"``: the tasks are submitted to the Dask distributed scheduler at
  that address (``dask scheduler`` and ``dask worker ADDRESS`` start one). Dask is imported
  only here, so it is needed only then (``pip install 'reorient[dask]'``).

A task that raises :class:`~ocp.errors.ReorientError` (a solve that failed, a bad input) comes
back as that exception in its slot and the other tasks carry on; any other exception is a bug
and stops the sweep.

Every task runs with the BLAS libraries numpy and scipy load pinned to one thread
(``threadpoolctl``), in this process too. Their thread count changes the last bits of some
dense linear algebra, and through the warm starts IPOPT's iterates (a different number of
iterations, plans equal to only ~1e-5); Dask's workers run single-threaded BLAS by default.
Pinning makes a task's result the same on every executor and on machines with any number of
cores, and avoids oversubscribing the cores with ``jobs`` processes times BLAS threads. For the
same reason local worker processes evaluate interpreted NLP derivatives on one thread
(:data:`ocp.transcription.derivatives.EVAL_THREADS`; their values do not depend on the thread count). The
OpenBLAS under IPOPT's MUMPS, which the CasADi wheel bundles and ``threadpoolctl`` does not see, runs
on one thread in every process (:func:`ocp.solver.ipopt.one_solver_thread`). What
tasks read from the on-disk cache (searched loops, gaits, reach verdicts) is computed the same
way by whichever process computes it, and used as read back (:mod:`ocp.cache`), so a result does
not depend on which process, task or earlier run wrote an entry either.
"""

from __future__ import annotations

import gc

from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, Callable, Sequence, TypeVar

from ocp.errors import InputError, ReorientError

__all__ = ["TaskDone", "run_tasks", "raise_failure", "DASK_HINT"]

T = TypeVar("T")
R = TypeVar("R")

DASK_HINT = "pip install 'reorient[dask]'"
CONNECT_TIMEOUT_S = 5.0


@dataclass(frozen=True)
class TaskDone:
    """One finished task, as handed to the ``progress`` callback of :func:`run_tasks`.

    Attributes
    ----------
    index : int
        Position of the task in ``tasks`` (tasks may finish out of order).
    done : int
        Tasks finished so far, this one included (``1 .. total``).
    total : int
        Number of tasks.
    value : object
        The task's result, or the :class:`~ocp.errors.ReorientError` it raised.
    """

    index: int
    done: int
    total: int
    value: Any

    @property
    def failed(self) -> bool:
        """The task raised a :class:`~ocp.errors.ReorientError`."""
        return isinstance(self.value, ReorientError)


def _call(fn: Callable[[T], R], task: T) -> R | ReorientError:
    """Run one task where it lands, BLAS single-threaded; a deliberate failure is returned, not raised."""
    from ocp.cache import one_blas_thread

    with one_blas_thread():
        try:
            return fn(task)
        except ReorientError as exc:
            return exc


def _worker_setup() -> None:
    """A local worker process evaluates NLP derivatives on one thread: ``jobs`` processes already
    share the cores (:data:`ocp.transcription.derivatives.EVAL_THREADS`)."""
    from ocp.transcription.derivatives import set_eval_threads

    set_eval_threads(1)


def run_tasks(fn: Callable[[T], R], tasks: Sequence[T], jobs: int = 1, scheduler: str | None = None,
              progress: Callable[[TaskDone], None] | None = None,
              timeout_s: float = CONNECT_TIMEOUT_S) -> list[R | ReorientError]:
    """Run ``fn(task)`` for every task; return the results in task order.

    Parameters
    ----------
    fn : callable
        A module-level function of one argument (it is pickled to other processes).
    tasks : sequence, length M
        Its arguments, one per task; each must be picklable when ``jobs > 1`` or a scheduler is
        given.
    jobs : int
        Local worker processes (``>= 1``); ignored when ``scheduler`` is given.
    scheduler : str, optional
        Address of a Dask distributed scheduler, e.g. ``"tcp://127.0.0.1:8786"``.
    progress : callable, optional
        Called in this process with a :class:`TaskDone` as each task finishes.
    timeout_s : float
        How long to try to reach the scheduler, and to wait for its first worker (s).

    Returns
    -------
    list, length M
        ``fn(tasks[k])``, or the :class:`~ocp.errors.ReorientError` it raised, at position ``k``.

    Raises
    ------
    InputError
        ``jobs < 1``; a scheduler but no Dask installed; a scheduler that cannot be reached or
        has no workers.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise InputError(f"must be an integer >= 1 (got {jobs!r})", field="jobs")
    if scheduler is not None and not (isinstance(scheduler, str) and scheduler.strip()):
        raise InputError(f"must be an address like tcp://HOST:8786 (got {scheduler!r})", field="scheduler")
    tasks = list(tasks)
    report = progress or (lambda done: None)
    if scheduler is not None:
        return _run_dask(fn, tasks, scheduler.strip(), timeout_s, report)
    if jobs == 1 or len(tasks) <= 1:
        results = []
        for k, task in enumerate(tasks):
            results.append(_call(fn, task))
            report(TaskDone(k, k + 1, len(tasks), results[-1]))
        return results
    return _run_pool(fn, tasks, min(jobs, len(tasks)), report)


def _run_pool(fn: Callable, tasks: list, jobs: int, report: Callable[[TaskDone], None]) -> list:
    results: list = [None] * len(tasks)
    pool = ProcessPoolExecutor(max_workers=jobs, initializer=_worker_setup)
    try:
        index = {pool.submit(_call, fn, task): k for k, task in enumerate(tasks)}
        for done, future in enumerate(as_completed(index), start=1):
            k = index[future]
            results[k] = future.result()
            report(TaskDone(k, done, len(tasks), results[k]))
    finally:
        pool.shutdown(wait=True, cancel_futures=True)  # after an error: drop what has not started
    return results


def _run_dask(fn: Callable, tasks: list, address: str, timeout_s: float, report: Callable[[TaskDone], None]) -> list:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise InputError(f"running on a Dask scheduler needs the optional 'dask' extra: {DASK_HINT}",
                         field="scheduler") from None
    failure = None
    try:
        client = Client(address, timeout=timeout_s, set_as_default=False)
    except ValueError as exc:
        failure = InputError(f"{address!r} is not a Dask scheduler address ({exc}); use e.g. tcp://HOST:8786",
                             field="scheduler")
    except OSError:  # includes TimeoutError
        failure = InputError(f"cannot reach a Dask scheduler at {address} within {timeout_s:g} s; start one with "
                             f"'dask scheduler' and 'dask worker {address}', or fix the address", field="scheduler")
    if failure is not None:
        # The Client that failed to start is garbage in a reference cycle; its __del__ closes its loop
        # runner under distributed's class-wide, non-reentrant LoopRunner lock. Collected later, inside
        # the next Client's start (which holds that lock), it deadlocked the test suite
        # (test_bad_executor_arguments). Collect it now, holding no lock.
        gc.collect()
        raise failure
    try:
        try:
            client.wait_for_workers(1, timeout=timeout_s)
        except TimeoutError:
            raise InputError(f"the Dask scheduler at {address} has no workers; start one with "
                             f"'dask worker {address}'", field="scheduler") from None
        futures = [client.submit(_call, fn, task, pure=False) for task in tasks]
        index = {future.key: k for k, future in enumerate(futures)}
        results: list = [None] * len(tasks)
        for done, future in enumerate(dask_completed(futures, loop=client.loop), start=1):
            k = index[future.key]
            results[k] = future.result()
            report(TaskDone(k, done, len(tasks), results[k]))
        return results
    finally:
        client.close()  # releases the futures: the scheduler forgets (and cancels) unfinished tasks


def raise_failure(results: Sequence[Any]) -> None:
    """Raise the first :class:`~ocp.errors.ReorientError` among ``results`` (for sweeps that need all)."""
    for value in results:
        if isinstance(value, ReorientError):
            raise value
