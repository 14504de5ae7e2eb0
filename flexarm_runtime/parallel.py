"""One process pool for every fan-out (reproduce, sweeps): results as they finish, clean Ctrl-C."""
from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, as_completed

__all__ = ["run_pool"]


def _ignore_sigint():
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_pool(fn, tasks: list, workers: int, collect) -> None:
    """Call ``collect(fn(task))`` for every task, computed in up to ``workers`` processes.

    Workers ignore SIGINT; on KeyboardInterrupt in the parent the pending tasks are
    cancelled and the workers stopped, then the interrupt propagates (what
    ``collect`` already received is kept by the caller).
    """
    pool = ProcessPoolExecutor(max_workers=max(1, min(workers, len(tasks))),
                               initializer=_ignore_sigint)
    try:
        for fut in as_completed([pool.submit(fn, t) for t in tasks]):
            collect(fut.result())
    except KeyboardInterrupt:
        procs = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:  # our own workers: stop the tasks they are in
            p.terminate()
        raise
    pool.shutdown()
