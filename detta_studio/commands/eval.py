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
  recording with gt skeletons or a COCO/PoseTrack keypoint file with its images.
Examples:
  detta eval mot --gt ../shared/data/reference/motmetrics_TUD/TUD-Campus/gt.txt --tracks ../shared/data/reference/motmetrics_TUD/TUD-Campus/test.txt
  detta eval mot --gt ../shared/data/mot15 --tracks /tmp/results/ --json /tmp/scores.json
  detta eval mot --gt /tmp/results.mcap
  detta eval freeflight --source penn --json /tmp/ff-penn.json --md /tmp/ff-penn.md
  detta eval freeflight --source synthetic --json /tmp/ff-synthetic.json
  detta eval head recordings/synthetic-seed0.mcap --json /tmp/head.json
  detta eval skeleton ../shared/data/posetrack18_sample/annotations/test_posetrack18_val.json --json /tmp/skeleton.json
"""

from __future__ import annotations

import argparse
from pathlib import Path

from detta_studio.analyze import DEFAULT_SKELETON_MODULE


def add_arguments(parser: argparse.ArgumentParser) -> None:
    kinds = parser.add_subparsers(dest="evaluation", metavar="WHAT", required=True)
    mot = kinds.add_parser("mot", help="multi-object tracking: HOTA, CLEAR MOT (MOTA, MOTP, FP, FN, IDS, FM, MT/PT/ML), IDF1",
                           description=(__doc__ or "").strip(), formatter_class=argparse.RawDescriptionHelpFormatter)
    mot.add_argument("--gt", required=True, help="gt.txt, sequence folder, folder of sequence folders, or MCAP with ground truth")
    mot.add_argument("--tracks", help="results .txt, folder of <sequence>.txt, or results MCAP (default: the --gt MCAP)")
    mot.add_argument("--drop-tracks-on-ignored", action="store_true",
                     help="also drop tracker boxes matched to ignored ground truth (MOT16+ style; default MOT15 style keeps them)")
    mot.add_argument("--json", metavar="FILE", help="write the scores to this JSON file")
    mot.set_defaults(evaluate=run_mot)
    freeflight = kinds.add_parser("freeflight", help="free-flight and filtering tables (PCKh, PCO, Hz per stride)",
                                  description=_FREEFLIGHT_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    _freeflight_arguments(freeflight)
    freeflight.set_defaults(evaluate=run_freeflight)

    head = kinds.add_parser("head", help="head orientation: PCO, mean angular error", description=(__doc__ or "").strip(),
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    head.add_argument("recording", help="MCAP recording with head labels")
    head.add_argument("--module", default="biternion", help="head module (default biternion)")
    head.add_argument("--weights", help="weights from detta train head (default: the shipped ones of --arch)")
    head.add_argument("--arch", default="fcn", choices=["fcn", "gcpr15"], help="which shipped weights (default fcn)")
    head.add_argument("--backend", default="onnx", choices=["onnx", "torch"], help="inference backend (default onnx)")
    head.add_argument("--json", metavar="FILE", help="write the result as JSON")
    head.add_argument("--no-progress", action="store_true", help="no progress bars")
    head.set_defaults(evaluate=_eval_head)

    skeleton = kinds.add_parser("skeleton", help="skeleton: PCKh per joint group, pixel offset",
                                description=(__doc__ or "").strip(), formatter_class=argparse.RawDescriptionHelpFormatter)
    skeleton.add_argument("source", help="MCAP recording with gt skeletons, or a COCO-style keypoint JSON")
    skeleton.add_argument("--images", help="for a keypoint JSON: the folder its image names are relative to")
    skeleton.add_argument("--module", default=DEFAULT_SKELETON_MODULE,
                          help=f"skeleton module: blazepose | mediapipe | googlenet (default {DEFAULT_SKELETON_MODULE})")
    skeleton.add_argument("--weights", help="googlenet: weights from detta train skeleton")
    skeleton.add_argument("--json", metavar="FILE", help="write the result as JSON")
    skeleton.add_argument("--no-progress", action="store_true", help="no progress bars")
    skeleton.set_defaults(evaluate=_eval_skeleton)


def run(args: argparse.Namespace) -> int:
    return args.evaluate(args)


def _mcap_tracks(path: Path) -> tuple[dict, dict, int]:
    """(ground truth, tracks, frames) from an MCAP: ground-truth channels and /detta/tracks."""
    from detta_studio.errors import DettaError
    from detta_studio.recording import channels
    from detta_studio.recording.reader import Recording

    with Recording(path) as recording:
        truth = recording.ground_truth()
        tracks = {}
        if recording.has_topic(channels.TRACKS):
            tracks = {int(m["frame"]): channels.decode_tracks(m) for m in recording.json_messages(channels.TRACKS)}
        frames = len(recording)
    if not truth and not tracks:
        raise DettaError(f"{path}: neither ground truth (/detta/gt/tracks) nor tracks (/detta/tracks)")
    return truth, tracks, frames


def _sequences(gt: Path, tracks: Path | None) -> dict:
    """{name: (ground truth, tracks, frames)} from the --gt and --tracks arguments."""
    from detta_studio.errors import DettaError
    from detta_studio.recording import motchallenge

    if not gt.exists():
        raise DettaError(f"{gt}: no such file or folder")
    if tracks is not None and not tracks.exists():
        raise DettaError(f"{tracks}: no such file or folder")
    if gt.suffix == ".mcap":
        truth, own_tracks, frames = _mcap_tracks(gt)
        if not truth:
            raise DettaError(f"{gt}: no ground truth (/detta/gt/tracks)")
        if tracks is None:
            if not own_tracks:
                raise DettaError(f"{gt}: no /detta/tracks; pass --tracks")
            return {gt.stem: (truth, own_tracks, frames)}
        return {gt.stem: (truth, _track_file(tracks, gt.stem), frames)}
    if tracks is None:
        raise DettaError("--tracks is needed unless --gt is a results MCAP")
    if gt.is_file():
        return {gt.parent.name if gt.name == "gt.txt" else gt.stem: (motchallenge.read_ground_truth(gt), _track_file(tracks, gt.parent.name), None)}
    sequences = {}
    for folder in motchallenge.find_sequences(gt):
        truth_path = folder / "gt" / "gt.txt"
        if not truth_path.is_file():
            continue
        result = tracks / f"{folder.name}.txt" if tracks.is_dir() else tracks
        if tracks.is_dir() and not result.is_file():
            continue
        info = motchallenge.read_seqinfo(folder / "seqinfo.ini")
        sequences[folder.name] = (motchallenge.read_ground_truth(truth_path), _track_file(result, folder.name), info.length)
    if not sequences:
        raise DettaError(f"{gt}: no sequence with gt/gt.txt and a matching results file in {tracks}")
    return sequences


def _track_file(path: Path, name: str) -> dict:
    from detta_studio.errors import DettaError
    from detta_studio.recording import motchallenge

    if path.suffix == ".mcap":
        return _mcap_tracks(path)[1]
    if path.is_dir():
        path = path / f"{name}.txt"
        if not path.is_file():
            raise DettaError(f"{path}: no such results file")
    return motchallenge.read_tracks(path)


def run_mot(args: argparse.Namespace) -> int:
    from detta_studio.evaluate import mot
    from detta_studio.files import check_outputs, write_json

    check_outputs({"--json": args.json}, [args.gt, args.tracks])
    sequences = _sequences(Path(args.gt), Path(args.tracks) if args.tracks else None)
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
    from detta_studio.config_cli import add_config_arguments
    from detta_studio.evaluate.freeflight import JointNoise
    from detta_studio.filters import FilterConfig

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


def add_source_arguments(parser: argparse.ArgumentParser) -> None:
    """The stages that make the observations of a recording source (also used by ``detta sweep gh``)."""
    stages = parser.add_argument_group("stages for synthetic / recording sources (observations are cached)")
    stages.add_argument("--tracker", default="gt", help="tracker, or gt for the ground-truth tracks (default gt: analysis "
                        "quality without tracking errors)")
    stages.add_argument("--detector", default="hog", help="detector when --tracker is not gt (default hog)")
    stages.add_argument("--head", default="biternion", help="head module, or none (default biternion)")
    stages.add_argument("--skeleton", default=DEFAULT_SKELETON_MODULE,
                        help=f"skeleton module, or none (default {DEFAULT_SKELETON_MODULE})")
    stages.add_argument("--head-options", default="{}", metavar="JSON", help="options of the head module")
    stages.add_argument("--skeleton-options", default="{}", metavar="JSON", help="options of the skeleton module")
    stages.add_argument("--speed-frames", type=int, default=150, help="frames the Hz of each stride is measured on (default 150)")
    stages.add_argument("--no-progress", action="store_true", help="no progress bars")


def source_pipeline_config(args: argparse.Namespace, filter_config=None):
    """The :class:`PipelineConfig` of a recording source's stages, from :func:`add_source_arguments`' flags."""
    from detta_studio.commands.run import module_options
    from detta_studio.filters import FilterConfig
    from detta_studio.pipeline import PipelineConfig

    options = module_options(args)
    return PipelineConfig(detector=args.detector, tracker=args.tracker, head=args.head, skeleton=args.skeleton,
                          filter=filter_config or FilterConfig(), **options)


def _recording_report(args: argparse.Namespace, predict) -> dict:
    """The free-flight report of a synthetic / recording source: quality replayed from the modules' cached
    stride-1 observations, Hz measured by running the analysis stage at each stride."""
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
    options = {"backend": args.backend, "architecture": args.arch}
    if args.weights:
        options["weights"] = args.weights
    module = make_head_module(args.module, options)
    training = getattr(module, "training", {})
    trained = set(training.get("split", {}).get("train_persons", []))
    result = evaluate_head(module, args.recording, trained, progress=not args.no_progress)
    result["module"] = {"name": args.module, **options, "weights": str(getattr(module, "weights_path", "")),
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

    source = check_input_file(args.source, "recording or keypoint file")
    check_outputs({"--json": args.json}, [source, args.images, args.weights])
    options = {"weights": args.weights} if args.weights else {}
    module = make_skeleton_module(args.module, options)
    trained_files = {Path(f).resolve() for f in getattr(module, "training", {}).get("config", {}).get("files", [])}
    if Path(args.source).resolve() in trained_files:
        raise DettaError(f"{args.source}: the model was trained on this file; evaluate on another one")
    result = evaluate_skeleton(module, args.source, args.images, progress=not args.no_progress)
    result["module"] = {"name": args.module, **options}
    groups = result["pckh"]
    print(f"{result['source']}: {result['people']} people in {result['frames']} frames; the module found no pose for {result['skipped']}")
    if not result["n"]:
        print("the ground truth labels no joints: nothing to score")
    print("PCKh@0.5 (%): " + "  ".join(f"{g} {v:.1f}" if v is not None else f"{g} -" for g, v in groups.items()))
    if result["offset_px"] is not None:
        print(f"mean offset {result['offset_px']:.1f} px over {result['n']} labelled joints")
    return _write_json(result, args.json)
