"""`gouraud batch` as a library call: expand the jobs, skip what the journal says is current,
run the rest where asked, record each output, write batch.json and the orbit movies."""
import datetime
import os
import platform
import time

from ..errors import UserError
from ..io.atomic import write_json
from . import execute
from .jobs import build_jobs, check_template, expand_inputs, job_record, template_root
from .journal import Journal

SUMMARY_NAME = "batch.json"
# Seconds between journal writes while jobs finish (and once at the end): a stopped batch
# loses at most this much of its record, never an output.
JOURNAL_EVERY = 1.0


def run_batch(inputs, template, shadings=(), orbit=None, settings=None, workers=None,
              scheduler=None, force=False, movie=None, fps=24, on_start=None, on_record=None,
              scene_settings=()):
    """Render every (input, shading, frame) to `template` and return the summary (the content
    of batch.json, plus its path). inputs: mesh or scene files, globs, manifests. settings:
    {width, height, q, max_depth, threads, cull_backfaces} for every job (None: not given).
    workers: local worker processes (None: this process); scheduler: a Dask address. on_start
    (count to render) and on_record(record) report progress. scene_settings: (dotted key,
    value) pairs applied to every input's scene (io.scene.apply_settings: --set)."""
    if workers is not None and scheduler is not None:
        raise UserError("--workers and --scheduler: give one (the cluster has its own workers)")
    check_template(template)
    started = time.time()
    # Worker processes start first: their start-up overlaps building the jobs.
    pool = execute.start_pool(workers) if workers is not None else None
    try:
        return _run(inputs, template, shadings, orbit, settings, workers, scheduler, force,
                    movie, fps, on_start, on_record, scene_settings, started, pool)
    finally:
        # run_workers shuts the pool down when it is done with it (again here is harmless);
        # with nothing to render, or after an error, the workers exit without being waited for.
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)


def _run(inputs, template, shadings, orbit, settings, workers, scheduler, force, movie, fps,
         on_start, on_record, scene_settings, started, pool):
    settings = tuple(sorted((k, v) for k, v in (settings or {}).items() if v is not None))
    specs = expand_inputs(inputs, tuple(shadings or ()), orbit, settings, tuple(scene_settings))
    jobs, failed_inputs = build_jobs(specs, template)
    movie_plan = None
    if movie is not None:
        from .movie import check_movie, plan_movies

        check_movie(movie)
        movie_plan = plan_movies(movie, jobs)
    root = template_root(template)
    journal = Journal(root)
    records = {}
    todo = []
    for job in jobs:
        if not force and journal.is_current(job.output, job.digest):
            records[job.index] = job_record(job, "skipped")
        else:
            todo.append(job)
    if on_start:
        on_start(len(todo))
    if not todo:
        stream = iter(())
    elif scheduler is not None:
        stream = execute.run_dask(todo, scheduler)
    elif workers is not None:
        stream = execute.run_workers(todo, workers, pool)
    else:
        stream = execute.run_local(todo)
    last_save = time.perf_counter()
    try:
        for record in stream:
            records[record["index"]] = record
            if record["status"] == "done":
                journal.record(record["output"], record["digest"])
            else:
                journal.forget(record["output"])
            if time.perf_counter() - last_save > JOURNAL_EVERY:
                journal.save()
                last_save = time.perf_counter()
            if on_record:
                on_record(record)
    finally:
        journal.save()
    ordered = [records[i] for i in sorted(records)]
    movies = []
    if movie_plan:
        from .movie import write_movies

        movies = write_movies(movie_plan, records, fps)
    summary = _summary(ordered, failed_inputs, template, workers, scheduler, force, started,
                       movies)
    summary["path"] = os.path.join(root, SUMMARY_NAME)
    os.makedirs(root, exist_ok=True)
    write_json(summary["path"], {k: v for k, v in summary.items() if k != "path"})
    return summary


def _summary(records, failed_inputs, template, workers, scheduler, force, started, movies):
    from .. import __version__

    counts = {"done": 0, "skipped": 0, "failed": 0}
    for r in records:
        counts[r["status"]] += 1
    counts["failed"] += sum(f.count for f in failed_inputs)
    where = (f"dask {scheduler}" if scheduler else f"{workers} local workers" if workers
             else "this process")
    return dict(
        date=datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        version=__version__, machine=platform.node(), template=template, ran_in=where,
        force=force, counts=counts, elapsed_s=round(time.time() - started, 3),
        inputs_failed=[dict(input=f.input, status="failed", error=f.error, jobs=f.count)
                       for f in failed_inputs],
        jobs=records, movies=movies)
