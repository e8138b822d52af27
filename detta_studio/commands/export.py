"""Export a recording's annotations as MOTChallenge gt.txt, COCO keypoints, PoseTrack-style JSON or our JSON.

The formats, field by field, are in the README (section "Annotation files").
Examples:
  detta export /tmp/tud.mcap --format mot --out /tmp/tud-gt.txt
  detta export /tmp/tud.mcap --db /tmp/tud.sqlite --format coco --out /tmp/tud-coco.json
"""

from __future__ import annotations

import argparse

FORMATS = ("mot", "coco", "posetrack", "json")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="the annotated MCAP recording")
    parser.add_argument("--db", help="annotation database (default: REC.annotations.sqlite beside the recording)")
    parser.add_argument("--format", required=True, choices=FORMATS, help="file format")
    parser.add_argument("--out", required=True, help="file to write")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from annotator.formats import RecordingFacts, export_rows
    from annotator.store import AnnotationStore, RecordingIdentity, default_db_path
    from detta_studio.errors import DettaError
    from detta_studio.recording.reader import Recording

    with Recording(args.recording) as recording:
        db = args.db or default_db_path(recording.path)
        if not Path(db).is_file():
            raise DettaError(f"{db}: no such annotation database (pass --db)")
        with AnnotationStore(db, RecordingIdentity.of(recording)) as store:
            rows = store.all()
        export_rows(rows, RecordingFacts.of(recording), args.format, args.out)
    print(f"wrote {args.out} ({len(rows)} rows, {len({r.track_id for r in rows})} tracks, format {args.format})")
    return 0
