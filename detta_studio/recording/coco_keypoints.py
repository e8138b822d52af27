"""COCO-style keypoint files (COCO, PoseTrack, the annotator's export) → per-image ground truth with the project's
8 upper-body joints.

Joints are found by the category's keypoint names:

* files with all of :data:`JOINT_NAMES` (the annotator's export) are read as they are;
* otherwise shoulders, elbows and wrists are taken by name, the **neck** is the midpoint of the shoulders, and the
  **head** is the midpoint of ``head_top`` and ``head_bottom`` (PoseTrack, MPII-style) or, failing those, of the two
  ears (COCO): the centre of the head, as the skeleton modules define it. A derived joint is labelled only when
  both of its sources are.

A keypoint counts as labelled when its flag ``v`` > 0 (COCO: 1 = labelled but occluded, 2 = visible; PoseTrack
uses 1 for every labelled joint), which is what PCKh scores. The PCKh head size is the annotation's
``head_size_px`` if present, else ``0.6 × the diagonal of bbox_head`` (MPII's convention), else unknown (NaN,
left out of PCKh). Boxes are the annotation's ``bbox`` (``x, y, w, h`` px), ids its ``track_id`` (else its
position in the image); ``iscrowd`` annotations are marked ``ignore``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from detta_studio.errors import DettaError
from detta_studio.types import JOINT_NAMES, GroundTruth, Skeleton, Tracks, TrackState

MPII_HEAD_FACTOR = 0.6


@dataclass(frozen=True)
class KeypointImage:
    """One image of a keypoint file: where it is, and its ground truth (tracks, skeleton, head sizes)."""

    path: Path
    truth: GroundTruth


def _joint_mapping(names: list[str], source: str) -> list[tuple[int, ...]]:
    """For each of our joints, the keypoint indices whose midpoint it is (one index = taken as it is)."""
    index = {name: i for i, name in enumerate(names)}
    if all(name in index for name in JOINT_NAMES):
        return [(index[name],) for name in JOINT_NAMES]
    needed = ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist")
    missing = [name for name in needed if name not in index]
    if missing:
        raise DettaError(f"{source}: the category's keypoints lack {', '.join(missing)}")
    if "head_top" in index and "head_bottom" in index:
        head = (index["head_top"], index["head_bottom"])
    elif "left_ear" in index and "right_ear" in index:
        head = (index["left_ear"], index["right_ear"])
    else:
        raise DettaError(f"{source}: no head keypoints (head_top + head_bottom, or left_ear + right_ear)")
    return [head, (index["left_shoulder"], index["right_shoulder"])] + [(index[name],) for name in needed]


def _joints(keypoints: np.ndarray, mapping: list[tuple[int, ...]]) -> tuple[np.ndarray, np.ndarray]:
    """(M, K, 3) COCO keypoints → (M, 8, 2) joints px and (M, 8) labelled flags."""
    joints = np.zeros((len(keypoints), len(JOINT_NAMES), 2))
    labelled = np.zeros((len(keypoints), len(JOINT_NAMES)), bool)
    for j, sources in enumerate(mapping):
        picked = keypoints[:, list(sources)]
        joints[:, j] = picked[:, :, :2].mean(axis=1)
        labelled[:, j] = (picked[:, :, 2] > 0).all(axis=1)
    return np.where(labelled[..., None], joints, np.nan), labelled


def read_keypoint_file(path: str | os.PathLike, images: str | os.PathLike | None = None) -> list[KeypointImage]:
    """Reads a COCO-style keypoint JSON. ``images``: folder the ``file_name`` entries are relative to (default: the
    first of the file's folder and its parent where the first image exists). Images without annotations are kept
    (no people). Raises DettaError naming the file and the problem."""
    path = Path(path)
    try:
        content = json.loads(path.read_text())
        categories = content["categories"]
        image_entries = content["images"]
        annotations = content["annotations"]
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise DettaError(f"{path}: not a readable JSON file ({error})") from None
    except (KeyError, TypeError) as error:
        raise DettaError(f"{path}: not a COCO keypoint file (missing {error})") from None
    person = [c for c in categories if c.get("keypoints")]
    if not person:
        raise DettaError(f"{path}: no category with keypoints")
    mapping = _joint_mapping(list(person[0]["keypoints"]), str(path))
    category_id = person[0].get("id")
    roots = [Path(images)] if images else [path.parent, path.parent.parent]
    first = image_entries[0]["file_name"] if image_entries else ""
    root = next((r for r in roots if (r / first).is_file()), roots[0])
    keypoint_count = len(person[0]["keypoints"])
    by_image: dict = {}
    for annotation in annotations:
        if annotation.get("category_id", category_id) == category_id:
            by_image.setdefault(annotation.get("image_id"), []).append(annotation)
    result = []
    for entry in image_entries:
        try:
            truth = _image_truth(by_image.get(entry["id"], []), mapping, keypoint_count)
            result.append(KeypointImage(root / entry["file_name"], truth))
        except (KeyError, TypeError, ValueError) as error:
            raise DettaError(f"{path}: image {entry.get('id')}: bad annotation ({error})") from None
    return result


def _image_truth(annotations: list[dict], mapping: list[tuple[int, ...]], keypoint_count: int) -> GroundTruth:
    """One image's people: boxes and ids as tracks, the 8 joints, head sizes, crowd annotations ignored."""
    n = len(annotations)
    keypoints = np.array([np.asarray(a["keypoints"], dtype=np.float64).reshape(keypoint_count, 3) for a in annotations])
    keypoints = keypoints.reshape(n, keypoint_count, 3)
    joints, labelled = _joints(keypoints, mapping)
    ids = np.array([a.get("track_id", k) for k, a in enumerate(annotations)], np.int64)
    boxes = np.array([a["bbox"] if a.get("bbox") else _keypoint_box(keypoints[k]) for k, a in enumerate(annotations)],
                     np.float64).reshape(n, 4)
    head_size = np.array([_head_size(a) for a in annotations], np.float64).reshape(n)
    tracks = Tracks(ids, boxes, np.zeros(n, np.int64), np.full(n, TrackState.CONFIRMED, np.int8))
    skeleton = Skeleton(ids, np.nan_to_num(joints), labelled.astype(np.float64), labelled)
    ignore = np.array([bool(a.get("iscrowd", False)) for a in annotations], bool).reshape(n)
    return GroundTruth(tracks, np.ones(n), ignore, skeleton=skeleton, head_size_px=head_size)


def _keypoint_box(keypoints: np.ndarray) -> list[float]:
    labelled = keypoints[keypoints[:, 2] > 0, :2]
    if len(labelled) == 0:
        return [0.0, 0.0, 0.0, 0.0]
    low, high = labelled.min(axis=0), labelled.max(axis=0)
    return [low[0], low[1], high[0] - low[0], high[1] - low[1]]


def _head_size(annotation: dict) -> float:
    if annotation.get("head_size_px") is not None:
        return float(annotation["head_size_px"])
    head_box = annotation.get("bbox_head")
    if head_box and len(head_box) == 4:
        return MPII_HEAD_FACTOR * float(np.hypot(head_box[2], head_box[3]))
    return float("nan")
