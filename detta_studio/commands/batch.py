"""Run the pipeline over many recordings on a Ray cluster; optional evaluation; one combined report.

Inputs: folders (their *.mcap), quoted glob patterns, .mcap files, or manifests (.txt: one path per line; .json: a
list of paths or {"path", "name", "options": {detta run flags without dashes}}). Per recording, its outputs go to
OUT/<name>/: results.mcap and stats.json (detta run's stats, the evaluation, and what --resume checks: the config
and the results file's size and SHA-256). One Ray task per recording, with declared CPUs and memory (and a GPU
share where the cluster has GPUs); a task whose worker dies is re-run (--retries), a recording that fails is
reported in one line and the others complete. Ctrl-C cancels the tasks and leaves only complete outputs. Each task's
analysis modules run as many inference threads as it declares CPUs (--cpus-per-task).
--evaluate scores each recording with ground truth: MOT (TrackEval's HOTA, CLEAR, IDF1), PCO and PCKh of the
filtered head and skeleton; the COMBINED row sums the MOT counts over recordings (TrackEval's way) and pools
PCO/PCKh over people. By default a local Ray cluster is started (--workers N CPUs); --address joins a running one.

Examples:
  detta batch recordings/ --out /tmp/batch --detector depth --evaluate --json /tmp/batch.json --md /tmp/batch.md
  detta batch 'fleet/2026-12-*/*.mcap' --out /tmp/batch --workers 2 --stride 2
  detta batch manifest.json --out /tmp/batch --address auto --resume
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from detta_studio.batch.cluster import TaskResources
    from detta_studio.pipeline_options import add_pipeline_arguments

    defaults = TaskResources()
    parser.add_argument("inputs", nargs="+", metavar="INPUT", help="folder, glob pattern, .mcap file, or manifest (.txt, .json)")
    parser.add_argument("--out", required=True, help="output folder: OUT/<recording>/results.mcap and stats.json")
    parser.add_argument("--evaluate", action="store_true", help="score against ground truth where a recording has it (MOT, PCO, PCKh)")
    parser.add_argument("--resume", action="store_true", help="skip recordings whose outputs are complete and valid for this config")
    parser.add_argument("--json", metavar="FILE", help="write the report (rows, combined metrics) as JSON")
    parser.add_argument("--md", metavar="FILE", help="write the report as a Markdown table")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    cluster = parser.add_argument_group("Ray cluster")
    cluster.add_argument("--address", help="join a running cluster: auto, HOST:PORT or ray://HOST:PORT (default: start a local one)")
    cluster.add_argument("--workers", type=int, help="CPUs of the local cluster (default: this machine's)")
    cluster.add_argument("--cpus-per-task", type=float, default=defaults.cpus, help=f"CPUs each recording's task declares (default {defaults.cpus:g}); its modules' inference threads "
                         "and OpenCV's follow unless --head-options / --skeleton-options set threads")
    cluster.add_argument("--memory-per-task", type=float, default=defaults.memory_mb, metavar="MB",
                         help=f"memory each task declares, MB (default {defaults.memory_mb:g})")
    cluster.add_argument("--gpus-per-task", type=float, help="GPUs each task declares (default: the cluster's GPUs / CPUs share, 0 without GPUs)")
    cluster.add_argument("--retries", type=int, default=defaults.retries, help=f"re-runs of a task whose worker died (default {defaults.retries})")
    add_pipeline_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from detta_studio.batch import inputs, report
    from detta_studio.batch.cluster import TaskResources
    from detta_studio.batch.driver import run_batch
    from detta_studio.batch.task import RecordingJob
    from detta_studio.errors import DettaError
    from detta_studio.files import atomic_output, write_json

    if args.cpus_per_task <= 0 or args.memory_per_task <= 0 or args.retries < 0:
        raise DettaError("--cpus-per-task and --memory-per-task must be > 0, --retries >= 0")
    out = Path(args.out)
    items = inputs.find_recordings(args.inputs)
    inputs.check_outside(items, out)
    configs = inputs.item_configs(items, args)
    jobs = [RecordingJob(item.name, item.path, configs[item.name], str(out / item.name), args.evaluate) for item in items]
    resources = TaskResources(args.cpus_per_task, args.memory_per_task, args.gpus_per_task, args.retries)
    result = run_batch(jobs, resources, args.address, args.workers, args.resume, progress=not args.no_progress)
    print(report.format_table(result))
    if args.json:
        write_json(args.json, result)
        print(f"wrote {args.json}")
    if args.md:
        with atomic_output(args.md) as temporary:
            temporary.write_text(report.format_markdown(result))
        print(f"wrote {args.md}")
    return 1 if result["failed"] else 0
