"""Row 9: sweep throughput (issue 6): case 3B over m_p with J_p = m_p/4, local pool vs Dask.

Registered after rows_more's.  The local process pool is the baseline for the
Dask ``LocalCluster`` (same number of worker processes, one thread each); the
target for the pool is 1000 points in <= 60 s, for Dask within 1.5x of the pool.
"""
from __future__ import annotations

import os
import tempfile
import time

from harness import Context, Figure, register


def _points(ctx: Context) -> int:
    return 40 if ctx.quick else 1000


@register("sweep throughput")
def sweep_throughput(ctx: Context) -> list[Figure]:
    from distributed import Client, LocalCluster

    from flexarm_runtime.sweep import parse_link, parse_vary, run_sweep
    npts = _points(ctx)
    workers = os.cpu_count() or 1
    varies = [parse_vary(f"m_p=2:8:{npts}")]
    links = [parse_link("J_p=m_p/4")]
    run_sweep("3B", [parse_vary("m_p=3:4:2")], links, workers=workers)   # warm compile caches
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_sweep("3B", varies, links, workers=workers, out=f"{tmp}/pool")
        t_pool = time.perf_counter() - t0
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            client.run(lambda: None)
            t0 = time.perf_counter()
            run_sweep("3B", varies, links, scheduler=cluster.scheduler_address,
                      out=f"{tmp}/dask")
            t_dask = time.perf_counter() - t0
        same = (open(f"{tmp}/pool/sweep-3B.csv").read() == open(f"{tmp}/dask/sweep-3B.csv").read())
    ctx.log(f"sweep {npts} points: pool {t_pool:.1f} s, dask {t_dask:.1f} s, tables identical: {same}")
    scale = 1000 / npts
    note = (f"{npts} points, scaled to 1000 (--quick)" if ctx.quick else "1000 points") + \
        f"; {workers} workers; pool and Dask tables identical: {same}"
    return [
        Figure("sweep 3B m_p=2:8 (J_p=m_p/4), 1000 points, local process pool", t_pool * scale,
               None, "s", "", ("<=", 60.0), note=note),
        Figure("same sweep on a Dask LocalCluster (same workers)", t_dask * scale, t_pool * scale,
               "s", "local pool", ("<=", 1.5 * t_pool * scale), note=note),
    ]
