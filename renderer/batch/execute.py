"""Where a batch's jobs run: in this process, in N local worker processes, or on a Dask
cluster. Each yields the jobs' records (worker.render_job) as they finish."""
import contextlib
import os

from ..errors import UserError
from .jobs import job_record
from .worker import render_job

# Times a local worker pool is restarted after a worker process died (its jobs are re-run).
POOL_RESTARTS = 3
# Seconds to wait for a Dask scheduler to answer.
CONNECT_TIMEOUT = 20


def run_local(jobs):
    """One process: each mesh loaded once, kernels warmed once, frame buffers reused."""
    for job in jobs:
        yield render_job(job)


def _init_worker():
    import atexit

    # As the command does (cli/main.py): idle OpenMP threads must not spin on a shared machine.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    # A worker's results are sent when it exits: skip the interpreter's teardown (freeing
    # Numba's and LLVM's objects, ~0.2 s), which the pool's shutdown would wait for.
    atexit.register(os._exit, 0)
    # What every job imports (numba, the pipeline, the image writer: ~0.7 s), done now, while
    # the parent is still building the jobs.
    from .. import api, pipeline  # noqa: F401


def start_pool(workers):
    """A pool of `workers` local processes, spawned now (a forked Numba/OpenMP runtime is not
    safe) so that their start-up overlaps what the caller does before it has jobs for them."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_init_worker)
    # The pool spawns a process per submitted call while none is idle.
    for _ in range(workers):
        pool.submit(int)
    return pool


def run_workers(jobs, workers, pool=None):
    """`workers` local processes (start_pool; `pool`: one already started, shut down here). A
    worker that dies costs only its unfinished jobs, which a new pool re-runs."""
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    pending = {job.index: job for job in jobs}
    for attempt in range(POOL_RESTARTS + 1):
        pool = pool or start_pool(workers)
        try:
            futures = [pool.submit(render_job, job) for job in pending.values()]
            for future in as_completed(futures):
                record = future.result()
                del pending[record["index"]]
                yield record
            return
        except BrokenProcessPool:
            if attempt == POOL_RESTARTS:
                break
        finally:
            # On Ctrl-C (or a closed generator) the queued jobs are dropped, not waited for.
            pool.shutdown(wait=True, cancel_futures=True)
            pool = None
    for job in pending.values():
        yield _lost(job, "a worker process died (and the re-runs too)")


def run_dask(jobs, address):
    """Jobs as tasks of the Dask cluster at `address` (tcp://host:8786). The workers need this
    package installed and the output folder at the same path. Dask re-runs the tasks of a worker
    that dies (up to its distributed.scheduler.allowed-failures); if the scheduler goes away, the
    jobs not yet done fail with one line each."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise UserError("--scheduler needs Dask: pip install 'gouraud-highlight[dask]'") from None
    with _quiet_dask_logs():
        try:
            client = Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise UserError(f"--scheduler {address}: cannot connect ({exc})") from None
        try:
            with client.as_current():  # as_completed finds the client through it
                futures = client.map(render_job, jobs, pure=False,
                                     key=[f"gouraud-{job.digest}-{job.index}" for job in jobs])
                by_key = {f.key: job for f, job in zip(futures, jobs)}
                for future in as_completed(futures):
                    try:
                        yield future.result()
                    except Exception as exc:  # KilledWorker (too many deaths), a lost scheduler
                        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                        yield _lost(by_key[future.key], f"{type(exc).__name__}: {first}")
                    future.release()
        finally:
            client.close()


@contextlib.contextmanager
def _quiet_dask_logs():
    """Dask's client logs a lost scheduler or worker with tracebacks on stderr; the batch reports
    each job it costs in one line instead."""
    import logging

    names = ["distributed"] + [n for n in logging.root.manager.loggerDict
                               if n.startswith("distributed.")]
    saved = {n: logging.getLogger(n).level for n in names}
    for n in names:
        logging.getLogger(n).setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for n, level in saved.items():
            logging.getLogger(n).setLevel(level)


def _lost(job, why):
    return job_record(job, "failed", error=f"{job.input}: not rendered: {why}")
