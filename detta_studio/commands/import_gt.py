"""Bring ground truth in: into a recording's /detta/gt/... channels (what `detta eval` reads) or an annotation db.

From an annotation file (or database) into a copy of the recording, or into the annotation database to start
annotating from it.

GT is a MOTChallenge gt.txt, COCO keypoints or PoseTrack-style JSON with our 8 joints, our annotation JSON, or an
annotation database (.sqlite). With --out, writes a copy of the recording whose ground-truth channels hold GT (what
`detta eval ...` reads); with --db, adds GT's rows to that annotation database (frames and tracks it already has
are kept).
Examples:
  detta import-gt /tmp/tud.mcap /tmp/tud.annotations.sqlite --out /tmp/tud-gt.mcap
  detta import-gt /tmp/tud.mcap /tmp/tud-coco.json --out /tmp/tud-gt.mcap
  detta import-gt /tmp/tud.mcap ../shared/data/mot15/TUD-Campus/gt/gt.txt --db /tmp/tud.annotations.sqlite
"""

from __future__ import annotations

import argparse

FORMATS = ("auto", "mot", "coco", "posetrack", "json", "db")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="the MCAP recording the ground truth belongs to")
    parser.add_argument("gt", help="ground-truth file or annotation database")
    parser.add_argument("--format", default="auto", choices=FORMATS, help="format of GT (default: from its content)")
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument("--out", help="write a copy of the recording with GT in its /detta/gt/... channels")
    target.add_argument("--db", help="add GT's rows to this annotation database")


def run(args: argparse.Namespace) -> int:
    from annotator.formats import is_database, read_annotations, write_ground_truth
    from annotator.store import AnnotationStore, RecordingIdentity
    from detta_studio.files import check_input_file, check_outputs
    from detta_studio.recording.reader import Recording

    gt = check_input_file(args.gt, "ground-truth file")
    check_outputs({"--out": args.out, "--db": args.db}, [args.recording, gt])
    with Recording(args.recording) as recording:
        identity = RecordingIdentity.of(recording)
        fmt = "db" if args.format == "auto" and is_database(gt) else args.format
        rows = read_annotations(recording, gt, fmt)
        tracks = len({r.track_id for r in rows})
        if args.out:
            config = {"command": "import-gt", "recording": str(recording.path), "gt": str(gt), "format": fmt}
            frames = write_ground_truth(recording, rows, args.out, config)
            print(f"wrote {args.out} ({frames} frames, {len(rows)} ground-truth rows, {tracks} tracks)")
            return 0
        with AnnotationStore(args.db, identity) as store:
            result = store.add(rows, client="import-gt", label=f"import {gt.name}")
        print(f"added {len(result.rows)} rows ({tracks} tracks) to {args.db}; {len(rows) - len(result.rows)} already there")
    return 0
