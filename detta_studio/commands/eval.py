"""Evaluate results against ground truth.

  detta eval mot: multi-object tracking scores (HOTA, CLEAR MOT, IDF1) per sequence and combined, through TrackEval's
  metric code. Ground truth: a gt.txt, a MOTChallenge sequence folder, a folder of sequence folders, or an MCAP with
  ground-truth channels. Tracks: a MOTChallenge results file, a folder of <sequence>.txt files, or a results MCAP
  (/detta/tracks); omit --tracks when --gt is a results MCAP holding both.
  detta eval freeflight: the paper's free-flight tables (III: PCKh per joint group, IV: PCO) for strides 1, 2, 3, 5,
  keep vs predict, with the analysis stage's Hz, and filtered-vs-raw tables (Fig. 3b / 4b).
  detta eval head: head orientation, module in isolation (given the ground-truth boxes): PCO@45°, mean absolute
  angular error (the paper's "offset") on a recording with head labels (gt head channel, or walking direction from
  gt tracks); persons the model was trained on are left out and named.
  detta eval skeleton: PCKh@0.5 per joint group (head/neck, shoulders, elbows, wrists) and mean pixel offset, on a
  recording with gt skeletons, a recording with --annotations made for it (a `detta annotate` database or a
  `detta export` file), or a COCO/PoseTrack keypoint file with its images.
Examples:
  detta eval mot --gt ../shared/data/reference/motmetrics_TUD/TUD-Campus/gt.txt --tracks ../shared/data/reference/motmetrics_TUD/TUD-Campus/test.txt
  detta eval mot --gt ../shared/data/mot15 --tracks /tmp/results/ --json /tmp/scores.json
  detta eval mot --gt /tmp/results.mcap
  detta eval freeflight --source penn --json /tmp/ff-penn.json --md /tmp/ff-penn.md
  detta eval freeflight --source synthetic --json /tmp/ff-synthetic.json
  detta eval head recordings/synthetic-seed0.mcap --json /tmp/head.json
  detta eval skeleton ../shared/data/posetrack18_sample/annotations/test_posetrack18_val.json --json /tmp/skeleton.json
  detta eval skeleton /tmp/tud.mcap --annotations detta_studio/evaluate/annotated/tud-campus.skeletons.json --module mediapipe
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser, selected: str | None = None) -> None:
    """The evaluations' parsers; when ``selected`` names one, only its flags are built (and their imports made)."""
    from detta_studio.commands._options import add_nested_commands

    add_nested_commands(parser, "evaluation", "WHAT", {
        "mot": ("multi-object tracking: HOTA, CLEAR MOT (MOTA, MOTP, FP, FN, IDS, FM, MT/PT/ML), IDF1", _mot_arguments),
        "freeflight": ("free-flight and filtering tables (PCKh, PCO, Hz per stride)", _freeflight_arguments),
        "head": ("head orientation: PCO, mean angular error", _head_arguments),
        "skeleton": ("skeleton: PCKh per joint group, pixel offset", _skeleton_arguments),
    }, selected, description=(__doc__ or "").strip())


def _mot_arguments(mot: argparse.ArgumentParser) -> None:
    mot.add_argument("--gt", required=True, help="gt.txt, sequence folder, folder of sequence folders, or MCAP with ground truth")
    mot.add_argument("--tracks", help="results .txt, folder of <sequence>.txt, or results MCAP (default: the --gt MCAP)")
    mot.add_argument("--drop-tracks-on-ignored", action="store_true",
                     help="also drop tracker boxes matched to ignored ground truth (MOT16+ style; default MOT15 style keeps them)")
    mot.add_argument("--json", metavar="FILE", help="write the scores to this JSON file")
    mot.set_defaults(evaluate=run_mot)


def _head_arguments(head: argparse.ArgumentParser) -> None:
    head.add_argument("recording", help="MCAP recording with head labels")
    head.add_argument("--module", default="biternion", help="head module (default biternion)")
    head.add_argument("--weights", help="weights from detta train head (default: the shipped ones of --arch)")
    head.add_argument("--arch", default="fcn", choices=["fcn", "gcpr15"], help="which shipped weights (default fcn)")
    head.add_argument("--backend", choices=["openvino", "onnx", "torch"],
                      help="inference backend (default: openvino in bfloat16 where the CPU computes it natively, else onnx)")
    head.add_argument("--json", metavar="FILE", help="write the result as JSON")
    head.add_argument("--no-progress", action="store_true", help="no progress bars")
    head.set_defaults(evaluate=_eval_head)


def _skeleton_arguments(skeleton: argparse.ArgumentParser) -> None:
    from detta_studio.analyze import DEFAULT_SKELETON_MODULE

    skeleton.add_argument("source", help="MCAP recording (with gt skeletons, or with --annotations), or a COCO-style keypoint JSON")
    skeleton.add_argument("--images", help="for a keypoint JSON: the folder its image names are relative to")
    skeleton.add_argument("--annotations", metavar="FILE",
                          help="for a recording: its skeleton ground truth from an annotation database (detta annotate) "
                               "or file (detta export), instead of its /detta/gt/skeleton channel")
    skeleton.add_argument("--module", default=DEFAULT_SKELETON_MODULE,
                          help=f"skeleton module: blazepose | tinypose | mediapipe | googlenet (default {DEFAULT_SKELETON_MODULE})")
    skeleton.add_argument("--weights", help="googlenet: weights from detta train skeleton")
    skeleton.add_argument("--skeleton-options", default="{}", metavar="JSON",
                          help="options of the module, e.g. '{\"precision\": \"f32\"}' for blazepose")
    skeleton.add_argument("--json", metavar="FILE", help="write the result as JSON")
    skeleton.add_argument("--no-progress", action="store_true", help="no progress bars")
    skeleton.set_defaults(evaluate=_eval_skeleton)


def run(args: argparse.Namespace) -> int:
    return args.evaluate(args)


def run_mot(args: argparse.Namespace) -> int:
    from detta_studio.evaluate import mot
    from detta_studio.evaluate.inputs import mot_sequences
    from detta_studio.files import check_outputs, write_json

    check_outputs({"--json": args.json}, [args.gt, args.tracks])
    sequences = mot_sequences(Path(args.gt), Path(args.tracks) if args.tracks else None)
    scores = mot.evaluate(sequences, drop_tracks_on_ignored=args.drop_tracks_on_ignored)
    print(mot.format_table(scores))
    if args.json:
        scores["settings"] = {"gt": args.gt, "tracks": args.tracks, "drop_tracks_on_ignored": args.drop_tracks_on_ignored,
                              "match": "IoU >= 0.5", "MOTP": "mean IoU of matched pairs, %"}
        write_json(args.json, scores)
        print(f"wrote {args.json}")
    return 0


_FREEFLIGHT_HELP = """Free-flight tables: strides 1, 2, 3, 5; keep (hold the last observation) vs predict (the filter).

Sources:
  penn       Penn Action's real joint trajectories (../shared/data/penn_action, its test split by default) with a
             stated observation-noise model standing in for the skeleton module (--noise-* flags): Gaussian
             (white + temporally correlated) plus outliers and dropouts, in head sizes. No head orientation.
  synthetic  the synthetic scene (exact ground truth), observations from the real analysis modules
  REC.mcap   any recording with ground truth (e.g. an annotator export)
Quality is replayed from the modules' stride-1 observations (modules are stateless per call); the Hz column is
measured by running the analysis stage at each stride.
"""


def _freeflight_arguments(parser: argparse.ArgumentParser) -> None:
    from detta_studio.commands._options import add_source_arguments
    from detta_studio.config_cli import add_config_arguments
    from detta_studio.evaluate.freeflight import JointNoise
    from detta_studio.filters import FilterConfig

    parser.description = _FREEFLIGHT_HELP

    parser.add_argument("--source", default="penn", help="penn, synthetic, or a recording with ground truth (default penn)")
    parser.add_argument("--split", default="test", choices=["train", "test", "all"], help="Penn Action split (default test)")
    parser.add_argument("--clips", type=int, help="Penn Action: at most this many clips")
    parser.add_argument("--strides", type=int, nargs="+", default=[1, 2, 3, 5], help="strides (default 1 2 3 5)")
    parser.add_argument("--stagger", action=argparse.BooleanOptionalAction, default=True, help="staggered phases")
    parser.add_argument("--json", metavar="FILE", help="write the report as JSON")
    parser.add_argument("--md", metavar="FILE", help="write the tables as Markdown")
    filters = parser.add_argument_group("the filter of the 'predict' column")
    add_config_arguments(filters, FilterConfig)
    noise = parser.add_argument_group("observation noise for --source penn (in head sizes)")
    add_config_arguments(noise, JointNoise, prefix="noise_")
    add_source_arguments(parser)
    parser.set_defaults(evaluate=run_freeflight)


def _recording_report(args: argparse.Namespace, predict) -> dict:
    """The free-flight report of a synthetic / recording source: quality replayed from the modules' cached
    stride-1 observations, Hz measured by running the analysis stage at each stride."""
    from detta_studio.commands._options import source_pipeline_config
    from detta_studio.evaluate import freeflight
    from detta_studio.evaluate.observations import source_observations
    from detta_studio.evaluate.speed import freeflight_speed
    from detta_studio.pipeline import build_stages
    from detta_studio.recording.reader import Recording

    config = source_pipeline_config(args, predict)
    observations, recording_path = source_observations(args.source, config, not args.no_progress)
    speed = None
    if recording_path is not None:
        with Recording(recording_path) as recording:
            stages = build_stages(config, recording)
            speed = freeflight_speed(recording, config, tuple(args.strides), (0, args.speed_frames), stages)
    hz = {stride: {"hz": cells["hz"], "analysis_ms_per_frame": cells["ms_per_frame"],
                   "per_frame_cost_cv": cells["per_frame_cost_cv"]} for stride, cells in (speed or {"strides": {}})["strides"].items()}
    report = freeflight.freeflight_report(observations, predict, tuple(args.strides), args.stagger, hz)
    report["speed"] = speed
    report["pipeline"] = config.to_json()
    return report


def run_freeflight(args: argparse.Namespace) -> int:
    from detta_studio.config_cli import config_from_arguments
    from detta_studio.errors import DettaError
    from detta_studio.evaluate import freeflight
    from detta_studio.files import atomic_output, check_outputs
    from detta_studio.filters import FilterConfig
    from detta_studio.paths import SHARED_DATA

    check_outputs({"--json": args.json, "--md": args.md}, [args.source])
    if not args.strides or min(args.strides) < 1:
        raise DettaError("--strides: positive integers")
    predict = config_from_arguments(FilterConfig, args)
    if predict.kind == "keep":
        raise DettaError("--filter keep: the 'predict' column needs a filter with a motion model")
    if args.source == "penn":
        noise = config_from_arguments(freeflight.JointNoise, args, prefix="noise_")
        observations = freeflight.penn_action_observations(SHARED_DATA / "penn_action", args.split, noise, args.clips)
        report = freeflight.freeflight_report(observations, predict, tuple(args.strides), args.stagger)
    else:
        report = _recording_report(args, predict)
    markdown = freeflight.freeflight_markdown(report)
    print(markdown)
    if args.md:
        with atomic_output(args.md) as temporary:
            temporary.write_text(markdown)
        print(f"wrote {args.md}")
    return _write_json(report, args.json)
def _write_json(result: dict, path: str | None) -> int:
    """Writes ``result`` to ``path`` (if given) and says so; the command's exit status (0)."""
    from detta_studio.files import write_json

    if path:
        write_json(path, result)
        print(f"wrote {path}")
    return 0


def _eval_head(args: argparse.Namespace) -> int:
    from detta_studio.analyze import make_head_module
    from detta_studio.evaluate.analysis import evaluate_head

    from detta_studio.files import check_outputs

    check_outputs({"--json": args.json}, [args.recording, args.weights])
    options = {"architecture": args.arch}
    if args.backend:
        options["backend"] = args.backend
    if args.weights:
        options["weights"] = args.weights
    module = make_head_module(args.module, options)
    training = getattr(module, "training", {})
    trained = set(training.get("split", {}).get("train_persons", []))
    result = evaluate_head(module, args.recording, trained, progress=not args.no_progress)
    result["module"] = {"name": args.module, **options, "backend": getattr(module, "backend", args.backend),
                        "precision": getattr(module, "precision", None), "weights": str(getattr(module, "weights_path", "")),
                        "trained_on": [d["recording"] for d in training.get("data", [])]}
    print(f"{result['recording']} ({result['label_method']}): {len(result['persons_scored'])} persons scored, "
          f"{len(result['persons_excluded_trained_on'])} left out (trained on)")
    if result["n"]:
        print(f"PCO@45 {result['pco']:.1f} %   mean angular error {result['mae_deg']:.1f} deg   "
              f"median {result['median_deg']:.1f} deg   n {result['n']}   skipped {result['skipped']}")
    return _write_json(result, args.json)


def _eval_skeleton(args: argparse.Namespace) -> int:
    from detta_studio.analyze import make_skeleton_module
    from detta_studio.errors import DettaError
    from detta_studio.evaluate.analysis import evaluate_skeleton
    from detta_studio.files import check_input_file, check_outputs
    from detta_studio.pipeline_options import options_flag

    source = check_input_file(args.source, "recording or keypoint file")
    check_outputs({"--json": args.json}, [source, args.images, args.weights, args.annotations])
    options = options_flag(args.skeleton_options, "--skeleton-options") | ({"weights": args.weights} if args.weights else {})
    module = make_skeleton_module(args.module, options)
    trained_files = {Path(f).resolve() for f in getattr(module, "training", {}).get("config", {}).get("files", [])}
    for scored in (args.source, args.annotations):
        if scored and Path(scored).resolve() in trained_files:
            raise DettaError(f"{scored}: the model was trained on this file; evaluate on another one")
    result = evaluate_skeleton(module, args.source, args.images, progress=not args.no_progress, annotations=args.annotations)
    result["module"] = {"name": args.module, **options}
    groups = result["pckh"]
    print(f"{result['source']}: {result['people']} people in {result['frames']} frames; the module found no pose for {result['skipped']}")
    if not result["n"]:
        print("the ground truth labels no joints: nothing to score")
    print("PCKh@0.5 (%): " + "  ".join(f"{g} {v:.1f}" if v is not None else f"{g} -" for g, v in groups.items()))
    if result["offset_px"] is not None:
        print(f"mean offset {result['offset_px']:.1f} px over {result['n']} labelled joints")
    return _write_json(result, args.json)
