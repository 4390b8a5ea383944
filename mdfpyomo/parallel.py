"""Independent tasks on dask: a LocalCluster, an existing scheduler, or this process.

The studies (:mod:`mdfpyomo.loop.tables`, :mod:`mdfpyomo.loop.robustness`)
and the stiction batch (:mod:`mdfpyomo.loopid.batch`) all run lists of
independent tasks the same way: ``workers`` single-threaded worker
processes of a ``dask.distributed`` LocalCluster (default min(tasks,
CPUs)), the cluster of a scheduler given its address, or this process
(``workers=0``).  The caller gets each result as soon as it arrives.
"""

from __future__ import annotations

import os


def run_tasks(fn, tasks: list, done, workers: int | None = None, scheduler: str | None = None,
              started=None, single_thread_blas: bool = False, shared=None) -> tuple[int, str]:
    """Call ``fn(task)`` for every task and ``done(result)`` as each one finishes.

    Parameters
    ----------
    fn : a picklable function of one task.
    tasks : the tasks (picklable).
    done : called in this process with each result, in the order they finish.
    workers : LocalCluster processes (default min(len(tasks), CPUs)); 0 runs
        every task here, in order.
    scheduler : address of an existing dask scheduler (``workers`` is then ignored).
    started : called once with ``(n_workers, where)`` when the workers are up.
    single_thread_blas : give every worker one BLAS thread (the workers are
        the parallelism), for numpy-heavy tasks.
    shared : data every task needs (a log, a model's settings): sent to each
        worker once, and the call is then ``fn(shared, task)``.

    Returns
    -------
    (n_workers, where): 0 and ``"serial (this process)"`` without dask.
    """
    if not tasks or (workers == 0 and not scheduler):
        if started:
            started(0, "serial (this process)")
        for t in tasks:
            done(fn(t) if shared is None else fn(shared, t))
        return 0, "serial (this process)"
    if single_thread_blas:
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(var, "1")
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        client = Client(scheduler)
        where = f"dask scheduler {scheduler}"
    else:
        n = workers or min(len(tasks), os.cpu_count() or 1)
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
        where = "dask LocalCluster"
    try:
        n_workers = len(client.scheduler_info()["workers"])
        if started:
            started(n_workers, where)
        if shared is None:
            futures = [client.submit(fn, t, pure=False) for t in tasks]
        else:
            data = client.scatter(shared, broadcast=True)
            futures = [client.submit(fn, data, t, pure=False) for t in tasks]
        for fut in as_completed(futures):
            done(fut.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return n_workers, where
