"""The batch driver: one Ray task per recording, the results gathered into one report.

Ray schedules the tasks by their declared resources, re-runs a task whose worker died (``TaskResources.retries``)
and cancels on Ctrl-C; this module only submits, collects and tidies up. A recording that fails (its task raises)
is one row with one line of error; the others carry on.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from detta_studio.batch.cluster import TaskResources, connected, error_line, wait_all
from detta_studio.batch.report import batch_report, recording_row
from detta_studio.batch.task import RecordingJob, finished_outputs, remove_outputs, run_recording

TASK_PREFIX = "detta-batch:"
"""Ray task names are ``detta-batch:<recording name>`` (a running task's worker shows ``ray::<name>``)."""


def with_task_threads(config, threads: int):
    """``config`` (a PipelineConfig) with ``threads`` in the options of its analysis modules that take one
    (:data:`~detta_studio.analyze.THREADED_MODULES`) unless they set it: the inference backends of a task use the
    CPUs it declared and no more. The thread count is part of the config, hence of the outputs' record."""
    from detta_studio.analyze import THREADED_MODULES

    options = {}
    for attribute in ("head", "skeleton"):
        key = f"{attribute}_options"
        if getattr(config, attribute) in THREADED_MODULES and "threads" not in getattr(config, key):
            options[key] = {**getattr(config, key), "threads": threads}
    return dataclasses.replace(config, **options)


def recording_task(job: RecordingJob, resume: bool, threads: int) -> dict:
    """What each Ray task runs: :func:`run_recording`, with OpenCV's thread pool sized to the task's ``threads``
    (its declared CPUs). The modules' inference threads are in the job's config (:func:`with_task_threads`); Ray
    sets ``OMP_NUM_THREADS`` (OpenMP, hence torch and OpenBLAS) to the declared CPUs itself. So tasks sharing a
    node do not oversubscribe it."""
    import cv2

    cv2.setNumThreads(threads)
    return run_recording(job, resume)


def discard_unfinished(job: RecordingJob) -> None:
    """Leaves a recording's output folder with complete, valid outputs or with nothing (empty folders removed)."""
    folder = Path(job.out)
    if finished_outputs(job) is None:
        remove_outputs(folder)
        if folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()


def run_batch(jobs: list[RecordingJob], resources: TaskResources = TaskResources(), address: str | None = None,
              workers: int | None = None, resume: bool = False, progress: bool = True) -> dict:
    """Runs every job as a Ray task (see :func:`~detta_studio.batch.cluster.connected` for ``address`` and
    ``workers``) and returns :func:`~detta_studio.batch.report.batch_report`. With ``resume``, recordings with
    valid outputs are not run again. On Ctrl-C the running tasks are cancelled, unfinished outputs removed and the
    KeyboardInterrupt raised again."""
    import ray

    start = time.perf_counter()
    stats_by_name: dict[str, dict] = {}
    errors: dict[str, str] = {}

    def collect(job: RecordingJob, stats: dict | None, error: BaseException | None) -> None:
        if error is None:
            stats_by_name[job.name] = stats
        else:
            errors[job.name] = error_line(error)
            discard_unfinished(job)

    jobs = [dataclasses.replace(job, config=with_task_threads(job.config, resources.threads)) for job in jobs]
    with connected(address, workers) as cluster:
        resources = resources.on(cluster)
        remote = ray.remote(recording_task)
        refs = {remote.options(**resources.options(TASK_PREFIX + job.name)).remote(job, resume, resources.threads): job
                for job in jobs}
        try:
            wait_all(refs, collect, "detta batch", "recording", progress)
        except KeyboardInterrupt:
            for job in jobs:
                if job.name not in stats_by_name:
                    discard_unfinished(job)
            raise
        per_task = {key: value for key, value in resources.options("").items() if key != "name"}
        cluster_record = {"address": address or "local", "nodes": sum(node["Alive"] for node in ray.nodes()),
                          "resources": cluster, "per_task": per_task}
    rows = [recording_row(job.name, job.path, stats_by_name.get(job.name), errors.get(job.name)) for job in jobs]
    in_job_order = {job.name: stats_by_name[job.name] for job in jobs if job.name in stats_by_name}  # sums in one fixed order
    return batch_report(rows, in_job_order, time.perf_counter() - start, cluster_record,
                        {"evaluate": jobs[0].evaluate if jobs else False, "resume": resume})
