"""Run a benchmark: print its table and optionally write its figures as JSON.

Benchmarks compare side by side in one run (ratios), because this machine is shared and noisy.
Examples:
  detta bench io --json /tmp/io.json
  detta bench annotator --browser
  detta bench interpolation --json /tmp/interpolation.json
  detta bench filters --json /tmp/filters.json
  detta bench tracking --data ../shared/data/mot15 --json /tmp/tracking.json
  detta bench tracking-scale --json /tmp/tracking-scale.json
  detta bench analysis --json /tmp/analysis.json
  detta bench hog --json /tmp/hog.json
  detta bench viz --json /tmp/viz.json
  detta bench realtime --json /tmp/realtime.json
  detta bench pipeline --frames 40 --json /tmp/pipeline.json
  detta bench batch --json /tmp/batch.json
"""

from __future__ import annotations

import argparse
import functools
import importlib

BENCHMARKS: dict[str, str] = {
    "io": "detta_studio.bench.io",
    "synthetic": "detta_studio.bench.synthetic",
    "annotator": "detta_studio.bench.annotator",
    "interpolation": "detta_studio.bench.interpolation",
    "filters": "detta_studio.bench.filters",
    "tracking": "detta_studio.bench.tracking",
    "tracking-scale": "detta_studio.bench.tracking_scale",
    "analysis": "detta_studio.bench.analysis",
    "hog": "detta_studio.bench.hog",
    "viz": "detta_studio.bench.viz",
    "realtime": "detta_studio.bench.realtime",
    "pipeline": "detta_studio.bench.pipeline",
    "batch": "detta_studio.bench.batch",
}
"""Benchmark name → module with ``add_arguments(parser)``, ``run(args) -> dict`` and ``format_table(result) -> str``."""


def add_arguments(parser: argparse.ArgumentParser, selected: str | None = None) -> None:
    """The benchmarks' parsers; when ``selected`` names one (the word after ``bench``), only its module is imported
    and the others are listed with their summaries (``detta bench io`` need not import the torch benchmarks)."""
    from detta_studio.cli import module_summary
    from detta_studio.commands._options import add_nested_commands

    add_nested_commands(parser, "benchmark", "BENCHMARK", {
        name: (module_summary(module_name), functools.partial(_benchmark_arguments, module_name))
        for name, module_name in BENCHMARKS.items()}, selected)


def _benchmark_arguments(module_name: str, parser: argparse.ArgumentParser) -> None:
    module = importlib.import_module(module_name)
    parser.description = (module.__doc__ or "").strip()
    module.add_arguments(parser)
    parser.add_argument("--json", metavar="FILE", help="write the figures to this JSON file")
    parser.set_defaults(benchmark_module=module)


def run(args: argparse.Namespace) -> int:
    from detta_studio.files import check_outputs, write_json

    # Whatever string argument of the benchmark names an existing file is one of its inputs.
    check_outputs({"--json": args.json}, [value for name, value in vars(args).items() if isinstance(value, str) and name != "json"])
    result = args.benchmark_module.run(args)
    print(args.benchmark_module.format_table(result))
    if args.json:
        write_json(args.json, result)
        print(f"wrote {args.json}")
    return 0
