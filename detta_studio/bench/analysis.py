"""Analysis modules side by side: crops/s of each module and backend at batch 1, 8 and 32, and the cost of one
analyze() call for 1, 5 and 20 people.

The people are real: ground-truth person boxes (mostly unoccluded, at least 60 px tall) from a recording, cut
out and laid side by side on one canvas frame, so every module sees the same people. "crops/s" times the model on
already cut crops, 32 of them per figure in calls of ``batch`` crops each (``predict_crops``; how a module splits a
call into forward passes is its own: mediapipe runs its crops one by one), so that every figure covers the same work
and no single call decides it; "frame" times one whole ``analyze(frame, tracks)`` call (cutting included), the
cost a pipeline pays per frame. Each figure is the best of ``--repeats`` rounds, the modules
alternating within a round. ``head.*`` is the default BiternionNet (``fcn``), ``head.gcpr15.*`` the GCPR'15
one; ``skeleton.blazepose`` is BlazePose's landmark model alone at its default precision (bfloat16 on OpenVINO
where the CPU computes it natively, else float32 on ONNX Runtime), ``skeleton.blazepose.f32`` the same in float32
on ONNX Runtime (what CPUs without bfloat16 run),
``skeleton.tinypose`` the net distilled here from ``blazepose`` (128 px crops, all in one pass),
``skeleton.mediapipe`` mediapipe's whole pose graph per crop (the reference the others' ``ratios`` are taken
against; ``--threads`` does not reach it: its graph runs one crop after the other with one inference thread);
``skeleton.googlenet`` has random weights (none ship; the cost does not depend on them).
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from detta_studio.types import Frame, Tracks, TrackState

BATCH_SIZES = (1, 8, 32)
PEOPLE_PER_FRAME = (1, 5, 20)
REFERENCE_SKELETON = "skeleton.mediapipe"
CELL_HW = (192, 96)  # canvas cell per person, px (height, width)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", nargs="?", help="MCAP with gt tracks (default: the synthetic sample, generated if missing)")
    parser.add_argument("--repeats", type=int, default=3, help="rounds; the best counts (default 3)")
    parser.add_argument("--threads", type=int, default=1,
                        help="intra-op threads for torch, ONNX Runtime and OpenVINO (default 1: on this shared 2-core machine, 2 threads made torch erratic; mediapipe always runs one)")
    parser.add_argument("--modules", default="head.torch,head.onnx,head.openvino,head.gcpr15.torch,head.gcpr15.onnx,"
                        "head.gcpr15.openvino,skeleton.mediapipe,"
                        "skeleton.blazepose,skeleton.blazepose.f32,skeleton.tinypose,skeleton.googlenet",
                        help="comma-separated subset of the modules (default all)")


def people_canvas(path: str, count: int) -> tuple[Frame, Tracks]:
    """A frame holding ``count`` real people side by side (each scaled into a cell with context around), and their
    boxes as tracks. People come from the recording's gt boxes, spread over its frames."""
    from detta_studio.analyze.crops import extract_crops
    from detta_studio.errors import DettaError
    from detta_studio.recording.reader import Recording

    cell_h, cell_w = CELL_HW
    columns = 8
    rows = int(np.ceil(count / columns))
    canvas = np.zeros((rows * cell_h, columns * cell_w, 3), np.uint8)
    boxes = []
    with Recording(path) as recording:
        truth = recording.ground_truth()
        candidates = [(i, b) for i, t in sorted(truth.items())
                      for b, v, ignored in zip(t.tracks.boxes, t.visibility, t.ignore) if v >= 0.8 and not ignored and b[3] >= 60]
        if len(candidates) < count:
            raise DettaError(f"{path}: only {len(candidates)} unoccluded gt people of 60 px or more, need {count}")
        picks = [candidates[k] for k in np.linspace(0, len(candidates) - 1, count).astype(int)]
        for slot, (index, box) in enumerate(picks):
            frame = recording.frame(index)
            # The person's box scaled to 70 % of the cell height, with the surrounding image as context.
            scale = 0.7 * cell_h / box[3]
            region_h, region_w = cell_h / scale, cell_w / scale
            centre = box[:2] + box[2:] / 2
            region = np.array([[centre[0] - region_w / 2, centre[1] - region_h / 2, region_w, region_h]])
            crop = extract_crops(frame.rgb, region, CELL_HW, min_side_px=1, clip=False).crops[0]
            top, left = (slot // columns) * cell_h, (slot % columns) * cell_w
            canvas[top : top + cell_h, left : left + cell_w] = crop
            boxes.append([left + cell_w / 2 - box[2] * scale / 2, top + 0.15 * cell_h, box[2] * scale, box[3] * scale])
    tracks = Tracks(np.arange(count), np.array(boxes), np.zeros(count, np.int64), np.full(count, TrackState.CONFIRMED, np.int8))
    return Frame(0, 0, canvas), tracks


def _make_modules(names: list[str], threads: int) -> dict:
    from detta_studio.analyze import make_head_module, make_skeleton_module
    from detta_studio.errors import DettaError

    factories = {
        "head.torch": lambda: make_head_module("biternion", {"backend": "torch", "architecture": "fcn", "threads": threads}),
        "head.onnx": lambda: make_head_module("biternion", {"backend": "onnx", "architecture": "fcn", "threads": threads}),
        "head.openvino": lambda: make_head_module("biternion", {"backend": "openvino", "architecture": "fcn", "threads": threads}),
        "head.gcpr15.torch": lambda: make_head_module("biternion", {"backend": "torch", "architecture": "gcpr15", "threads": threads}),
        "head.gcpr15.onnx": lambda: make_head_module("biternion", {"backend": "onnx", "architecture": "gcpr15", "threads": threads}),
        "head.gcpr15.openvino": lambda: make_head_module("biternion", {"backend": "openvino", "architecture": "gcpr15", "threads": threads}),
        "skeleton.mediapipe": lambda: make_skeleton_module("mediapipe", {}),
        "skeleton.blazepose": lambda: make_skeleton_module("blazepose", {"threads": threads}),
        "skeleton.blazepose.f32": lambda: make_skeleton_module("blazepose", {"precision": "f32", "threads": threads}),
        "skeleton.tinypose": lambda: make_skeleton_module("tinypose", {"threads": threads}),
        "skeleton.googlenet": lambda: make_skeleton_module("googlenet", {"untrained": True, "threads": threads}),
    }
    unknown = [n for n in names if n not in factories]
    if unknown:
        raise DettaError(f"--modules: unknown {', '.join(unknown)} (known: {', '.join(factories)})")
    return {name: factories[name]() for name in names}


def run(args: argparse.Namespace) -> dict:
    from detta_studio.synthetic.sample import sample_recording

    path = args.recording or str(sample_recording())
    frame, tracks = people_canvas(path, max(max(BATCH_SIZES), max(PEOPLE_PER_FRAME)))
    modules = _make_modules([m.strip() for m in args.modules.split(",") if m.strip()], args.threads)
    crops = {name: {b: module.crops(frame, tracks.take(np.arange(b))).crops for b in BATCH_SIZES} for name, module in modules.items()}
    for name, module in modules.items():  # warm-up: first calls allocate and pick kernels
        module.predict_crops(crops[name][1])
        module.analyze(frame, tracks.take(np.arange(1)))
    best_batch = {name: {b: np.inf for b in BATCH_SIZES} for name in modules}
    best_frame = {name: {n: np.inf for n in PEOPLE_PER_FRAME} for name in modules}
    for _ in range(max(1, args.repeats)):
        for name, module in modules.items():
            for b in BATCH_SIZES:
                calls = max(BATCH_SIZES) // b
                start = time.perf_counter()
                for _ in range(calls):
                    module.predict_crops(crops[name][b])
                best_batch[name][b] = min(best_batch[name][b], (time.perf_counter() - start) / calls)
            for n in PEOPLE_PER_FRAME:
                start = time.perf_counter()
                module.analyze(frame, tracks.take(np.arange(n)))
                best_frame[name][n] = min(best_frame[name][n], time.perf_counter() - start)
    import torch

    figures = {
        name: {
            "crops_per_s": {str(b): b / best_batch[name][b] for b in BATCH_SIZES},
            "frame_s": {str(n): best_frame[name][n] for n in PEOPLE_PER_FRAME},
            "skipped_of_32": len(modules[name].crops(frame, tracks).skipped),
        }
        for name in modules
    }
    return {
        "recording": path,
        "modules": figures,
        "ratios": skeleton_ratios(figures),
        "repeats": args.repeats,
        "threads": args.threads,
        "machine": f"{platform.machine()}, Python {platform.python_version()}, torch {torch.__version__}",
    }


def skeleton_ratios(figures: dict) -> dict:
    """Crops/s of every other skeleton module over the reference's (``skeleton.mediapipe``), per batch size, and
    the ratio of their ``analyze()`` times for 20 people: ``{name: {"crops_per_s": {"1": r, ...}, "frame_20p": r}}``
    (empty without the reference)."""
    if REFERENCE_SKELETON not in figures:
        return {}
    reference = figures[REFERENCE_SKELETON]
    return {
        name: {"crops_per_s": {b: own["crops_per_s"][b] / reference["crops_per_s"][b] for b in own["crops_per_s"]},
               "frame_20p": reference["frame_s"]["20"] / own["frame_s"]["20"]}
        for name, own in figures.items() if name.startswith("skeleton.") and name != REFERENCE_SKELETON
    }


def format_table(result: dict) -> str:
    lines = [f"people from {result['recording']}, {result['threads']} threads, best of {result['repeats']}",
             f"{'module':<28}" + "".join(f"{'crops/s @' + str(b):>14}" for b in BATCH_SIZES)
             + "".join(f"{'ms/frame ' + str(n) + 'p':>14}" for n in PEOPLE_PER_FRAME)]
    for name, figures in result["modules"].items():
        lines.append(f"{name:<28}" + "".join(f"{figures['crops_per_s'][str(b)]:>14.1f}" for b in BATCH_SIZES)
                     + "".join(f"{1000 * figures['frame_s'][str(n)]:>14.1f}" for n in PEOPLE_PER_FRAME))
    for name, ratio in result.get("ratios", {}).items():
        lines.append(f"{name} / {REFERENCE_SKELETON}: crops/s "
                     + " ".join(f"{ratio['crops_per_s'][str(b)]:.1f}x @{b}" for b in BATCH_SIZES)
                     + f", analyze() for 20 people {ratio['frame_20p']:.1f}x faster")
    return "\n".join(lines)
