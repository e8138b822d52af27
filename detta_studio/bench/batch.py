"""Batch throughput: the same short synthetic recordings through a serial loop, then Ray with 1 and 2 workers.

All in one run, each recording run by the same function (:func:`detta_studio.batch.task.run_recording`: the
pipeline with the given flags — by default the pipeline's own modules — results MCAP and stats written) with the
same configuration: that of a task declaring 1 CPU (:func:`~detta_studio.batch.driver.with_task_threads`: one
inference thread per module; OpenCV and torch at 1 thread).

* **serial**: a loop in this process, after one untimed recording (imports, first sessions).
* **Ray, N workers** (N = 1, 2), each on a new local cluster (its start-up timed on its own, ``cluster_start_s``):
  first the batch on the cluster's fresh workers (``ray_cold``: what ``detta batch`` costs once the cluster is up,
  every worker starting and importing torch, ONNX Runtime and the modules), then the same batch again on the now
  warm workers (``ray``: the throughput, from the first submission to the last result). ``worker_start_s`` =
  cold − warm.
* ``overhead_per_task_s``: the median round trip, on a warm worker of the 1-worker cluster, of a task that takes a
  real job and returns a real recording's stats (what Ray adds to each recording's task: scheduling, arguments,
  result), put against the processing time of a 30 s recording at the serial loop's seconds per frame;
  ``overhead_from_wall_s`` = (Ray 1 worker, warm − serial) / recordings, the same read off the wall times (noisy).
* ``session_share_2_vs_1``: the CPU seconds two busy processes of this session get in 3 s against one (2.0 on an
  idle machine): this kernel shares CPU between sessions (autogroup), so under other sessions' load it caps what
  two workers can gain over one, whatever Ray does. Measured before the Ray runs.
* ``cpu``: per run, the tasks' CPU seconds summed (``seconds``: the same work should cost the same in every run,
  whatever the load; more with 2 workers would mean they get in each other's way) and their CPU time / wall time
  (``mean``: summed, ``max``: the highest task's): at most about the declared 1 CPU when a task keeps to its
  threads. ``processing_s``: the pipeline's own seconds summed.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

RECORDING_30S = 30.0
ROUND_TRIPS = 20
SHARE_PROBE_S = 3.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from detta_studio.pipeline_options import add_pipeline_arguments

    parser.add_argument("--recordings", type=int, default=8, help="synthetic recordings (default 8)")
    parser.add_argument("--duration", type=float, default=2.0, help="seconds per recording (default 2)")
    parser.add_argument("--people", type=int, default=2, help="people per recording (default 2)")
    add_pipeline_arguments(parser)
    parser.set_defaults(detector="depth")  # what `detta run` picks for the synthetic scene (depth and a calibration)


def _echo(job, stats: dict) -> dict:
    """An empty task with a recording task's traffic: a job in, a recording's stats out."""
    return stats


def _spin(seconds: float, results) -> None:
    """Busy for ``seconds`` of wall time; puts the CPU seconds it got meanwhile into ``results``."""
    start, end = os.times(), time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass
    usage = os.times()
    results.put(usage.user - start.user + usage.system - start.system)


def _session_share(processes: int) -> float:
    """CPU seconds that ``processes`` busy processes of this session get together in :data:`SHARE_PROBE_S`."""
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    results = context.Queue()
    spinners = [context.Process(target=_spin, args=(SHARE_PROBE_S, results)) for _ in range(processes)]
    for spinner in spinners:
        spinner.start()
    total = sum(results.get() for _ in spinners)
    for spinner in spinners:
        spinner.join()
    return total


def _cpu(report: dict) -> dict:
    """The tasks' CPU seconds summed (``seconds``), and their CPU time / wall time: summed over the run's tasks
    (``mean``) and the highest single task's (``max``)."""
    rows = [row for row in report["rows"] if row["status"] == "done"]
    return {"seconds": report["cpu_s"], "mean": report["cpu_s"] / report["task_s"],
            "max": max(row["cpu_s"] / row["task_s"] for row in rows)}


def _ray_runs(jobs, workers: int, stats: dict) -> dict:
    """On a new local cluster of ``workers``: its start-up, the batch on fresh and then on warm workers, and (1
    worker) the round trip of :func:`_echo` on a warm worker."""
    import ray

    from detta_studio.batch.cluster import TaskResources, connected
    from detta_studio.batch.driver import run_batch
    from detta_studio.errors import DettaError

    start = time.perf_counter()
    with connected(workers=workers):
        started = time.perf_counter()
        reports = {}
        for state in ("cold", "warm"):
            reports[state] = run_batch(jobs(f"ray{workers}-{state}"), progress=False)
            if reports[state]["failed"]:
                raise DettaError(f"bench batch: {reports[state]['failed']} recordings failed on Ray ({state} workers)")
        echo = ray.remote(_echo).options(**TaskResources().options("detta-bench:echo"))
        job = jobs("echo")[0]
        ray.get([echo.remote(job, stats) for _ in range(3)])  # the function exported to the workers
        round_trips = []
        for _ in range(ROUND_TRIPS):
            tick = time.perf_counter()
            ray.get(echo.remote(job, stats))
            round_trips.append(time.perf_counter() - tick)
    pids = {state: {row["worker"]["pid"] for row in report["rows"]} for state, report in reports.items()}
    return {"cluster_start_s": started - start, "cold": reports["cold"], "warm": reports["warm"],
            "round_trip_s": statistics.median(round_trips), "warm_workers_reused": pids["warm"] <= pids["cold"]}


def run(args: argparse.Namespace) -> dict:
    from dataclasses import replace

    import cv2
    import torch

    from detta_studio.batch.cluster import TaskResources
    from detta_studio.batch.driver import with_task_threads
    from detta_studio.batch.task import RecordingJob, run_recording
    from detta_studio.errors import DettaError
    from detta_studio.pipeline_options import pipeline_config_from_arguments
    from detta_studio.synthetic import SceneConfig, write_synthetic_recording

    if args.recordings < 1 or args.duration <= 0:
        raise DettaError("--recordings must be >= 1 and --duration > 0")
    config = pipeline_config_from_arguments(args)
    threads = TaskResources().threads  # a task's declared CPUs: 1
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="detta-bench-batch-") as folder:
        folder = Path(folder)
        scene = SceneConfig(duration_s=args.duration, people=args.people)
        paths = []
        for seed in range(1, args.recordings + 1):
            path = folder / "in" / f"seed{seed}.mcap"
            write_synthetic_recording(path, replace(scene, seed=seed), progress=False)
            paths.append(path)

        def jobs(run_name: str, task_config=config) -> list:
            return [RecordingJob(p.stem, str(p), task_config, str(folder / run_name / p.stem)) for p in paths]

        # The serial loop as a 1-CPU task runs (batch.driver.recording_task; Ray sets OMP_NUM_THREADS for torch).
        cv2.setNumThreads(threads)
        torch.set_num_threads(threads)
        serial_config = with_task_threads(config, threads)
        run_recording(jobs("serial-warm-up", serial_config)[0])
        tick = time.perf_counter()
        serial_stats = [run_recording(job) for job in jobs("serial", serial_config)]
        serial_s = time.perf_counter() - tick
        serial_cpu = [stats["batch"]["usage"] for stats in serial_stats]
        session_share = _session_share(2) / _session_share(1)
        runs = {str(workers): _ray_runs(jobs, workers, serial_stats[0]) for workers in (1, 2)}
    frames = sum(stats["frames"] for stats in serial_stats)
    warm = {key: run["warm"]["wall_s"] for key, run in runs.items()}
    cold = {key: run["cold"]["wall_s"] for key, run in runs.items()}
    overhead = runs["1"]["round_trip_s"]
    seconds_per_frame = serial_s / frames
    recording_30s = RECORDING_30S * scene.fps * seconds_per_frame
    return {
        "serial_s": serial_s,
        "ray": warm,
        "speedup_2_vs_1": warm["1"] / warm["2"],
        "overhead_per_task_s": overhead,
        "ray_cold": cold,
        "speedup_2_vs_1_cold": cold["1"] / cold["2"],
        "worker_start_s": {key: cold[key] - warm[key] for key in runs},
        "cluster_start_s": {key: run["cluster_start_s"] for key, run in runs.items()},
        "overhead_from_wall_s": (warm["1"] - serial_s) / args.recordings,
        "recordings": args.recordings,
        "frames": frames,
        "seconds_per_frame": seconds_per_frame,
        "recording_30s_s": recording_30s,
        "overhead_share_of_30s_recording": overhead / recording_30s,
        "processing_s": {"serial": sum(stats["seconds"] for stats in serial_stats),
                         **{key: run["warm"]["processing_s"] for key, run in runs.items()}},
        "cpu": {"serial": {"seconds": sum(u["cpu_s"] for u in serial_cpu),
                           "mean": sum(u["cpu_s"] for u in serial_cpu) / sum(u["wall_s"] for u in serial_cpu),
                           "max": max(u["cpu_s"] / u["wall_s"] for u in serial_cpu)},
                **{key: _cpu(run["warm"]) for key, run in runs.items()},
                **{f"{key}_cold": _cpu(run["cold"]) for key, run in runs.items()}},
        "session_share_2_vs_1": session_share,
        "warm_workers_reused": {key: run["warm_workers_reused"] for key, run in runs.items()},
        "load_average": {"before": list(load_before), "after": list(os.getloadavg())},
        "config": serial_config.to_json(),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.python_version()}, {time.strftime('%Y-%m-%d %H:%M')}",
    }


def format_table(result: dict) -> str:
    def cpu(key: str) -> str:
        return f"{result['cpu'][key]['seconds']:>7.1f}{result['cpu'][key]['mean']:>14.2f} / {result['cpu'][key]['max']:.2f}"

    before, after = result["load_average"]["before"][0], result["load_average"]["after"][0]
    processing = result["processing_s"]
    lines = [
        f"{result['recordings']} recordings, {result['frames']} frames ({result['seconds_per_frame'] * 1e3:.0f} ms/frame serial)",
        f"{'run':<16}{'new workers s':>15}{'warm workers s':>16}{'pipeline s':>12}{'CPU s':>7}{'CPU/wall mean / max':>21}",
        f"{'serial loop':<16}{'':>15}{result['serial_s']:>16.1f}{processing['serial']:>12.1f}{cpu('serial')}",
    ]
    for key in ("1", "2"):
        name = f"ray, {key} worker" + ("s" if key != "1" else "")
        lines.append(f"{name:<16}{result['ray_cold'][key]:>15.1f}{result['ray'][key]:>16.1f}{processing[key]:>12.1f}{cpu(key)}")
    lines += [
        "pipeline s: the pipeline's own seconds summed over the recordings (warm runs); CPU s: the tasks' CPU seconds "
        "summed; CPU/wall: the tasks' CPU time / wall time (each declares 1 CPU)",
        f"speed-up 2 vs 1 worker: {result['speedup_2_vs_1']:.2f}x warm (target >= 1.7x), "
        f"{result['speedup_2_vs_1_cold']:.2f}x on new workers; the CPU this session gets with 2 busy processes "
        f"against 1: {result['session_share_2_vs_1']:.2f}x",
        f"overhead per task (round trip of an empty task with a recording's job and stats, warm worker): "
        f"{result['overhead_per_task_s'] * 1e3:.1f} ms = {100 * result['overhead_share_of_30s_recording']:.3f} % of a 30 s "
        f"recording's {result['recording_30s_s']:.0f} s (target <= 5 %); from the wall times: "
        f"{result['overhead_from_wall_s']:.2f} s",
        f"start-up: cluster {result['cluster_start_s']['1']:.1f} / {result['cluster_start_s']['2']:.1f} s, new workers "
        f"{result['worker_start_s']['1']:.1f} / {result['worker_start_s']['2']:.1f} s (1 / 2 workers, once per batch)",
        f"load average (1 min) {before:.1f} before, {after:.1f} after, on {result['machine']}",
    ]
    return "\n".join(lines)
