"""Check a local copy of the public datasets the real-data tests, benchmarks and evaluations read.

`detta data check DIR` compares DIR (default ../shared/data) with the project's manifest (detta_studio/datasets.json:
each dataset's source, licence, layout, file checksums) and says per dataset what is missing or differs, and where
to get it. Exit status 0 when every dataset checked is complete, 1 otherwise. Nothing is downloaded.
Examples:
  detta data check ../shared/data
  detta data check ~/data --dataset mot15 --dataset penn_action
"""

from __future__ import annotations

import argparse

SHOWN_PATHS = 8
"""Missing or differing paths listed per dataset (then a count of the rest)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    check = actions.add_parser("check", help="say what of the datasets is missing or differs under DIR")
    check.add_argument("folder", nargs="?", metavar="DIR", help="the data folder (default: ../shared/data beside the project)")
    check.add_argument("--dataset", action="append", metavar="NAME", help="check only this dataset (repeatable)")


def _listed(paths: list[str]) -> str:
    shown = ", ".join(paths[:SHOWN_PATHS])
    return shown + (f" and {len(paths) - SHOWN_PATHS} more" if len(paths) > SHOWN_PATHS else "")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from detta_studio.datasets import check_data, load_manifest
    from detta_studio.errors import DettaError
    from detta_studio.paths import SHARED_DATA

    root = Path(args.folder) if args.folder else SHARED_DATA
    if not root.is_dir():
        raise DettaError(f"{root}: no such folder")
    manifest = load_manifest()
    unknown = [name for name in args.dataset or [] if name not in manifest]
    if unknown:
        raise DettaError(f"--dataset {', '.join(unknown)}: unknown (choose from {', '.join(manifest)})")
    checks = check_data(root, args.dataset, manifest)
    print(f"data folder {root.resolve()}")
    for check in checks:
        spec = manifest[check.name]
        found = check.expected - len(check.missing) - len(check.differing)
        print(f"{check.name:<20} {check.status:<11} {found}/{check.expected} entries as expected   ({spec['title']})")
        if check.missing:
            print(f"  missing: {_listed(check.missing)}")
        if check.differing:
            print(f"  differs from the manifest's checksum: {_listed(check.differing)}")
        if check.status != "ok":
            print(f"  source: {spec['source']}\n  licence: {spec['licence']}\n  layout: {spec['layout']}")
    complete = all(check.status == "ok" for check in checks)
    print("all complete" if complete else "some data is missing or differs: tests that need it skip with the reason")
    return 0 if complete else 1
