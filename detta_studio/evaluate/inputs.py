"""The inputs of a MOT evaluation: which ground truth and which tracks ``detta eval mot`` compares, per sequence."""

from __future__ import annotations

from pathlib import Path

from detta_studio.errors import DettaError
from detta_studio.recording import channels, motchallenge
from detta_studio.recording.reader import Recording


def _mcap_tracks(path: Path) -> tuple[dict, dict, int]:
    """(ground truth, tracks, frames) from an MCAP: ground-truth channels and /detta/tracks."""
    with Recording(path) as recording:
        truth = recording.ground_truth()
        tracks = {}
        if recording.has_topic(channels.TRACKS):
            tracks = {int(m["frame"]): channels.decode_tracks(m) for m in recording.json_messages(channels.TRACKS)}
        frames = len(recording)
    if not truth and not tracks:
        raise DettaError(f"{path}: neither ground truth (/detta/gt/tracks) nor tracks (/detta/tracks)")
    return truth, tracks, frames


def mot_sequences(gt: Path, tracks: Path | None) -> dict:
    """``{sequence name: (ground truth, tracks, frames or None)}`` to score from a ground-truth path (gt.txt, a
    MOTChallenge sequence folder, a folder of them, or an MCAP with ground-truth channels) and a tracks path (a
    MOTChallenge results file, a folder of ``<sequence>.txt``, or a results MCAP; None: the ``gt`` MCAP's own
    ``/detta/tracks``). DettaError naming the path when a file is missing or holds neither."""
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
    """Tracks by frame of sequence ``name`` from a results MCAP, a results file or a folder of ``<name>.txt``."""
    if path.suffix == ".mcap":
        return _mcap_tracks(path)[1]
    if path.is_dir():
        path = path / f"{name}.txt"
        if not path.is_file():
            raise DettaError(f"{path}: no such results file")
    return motchallenge.read_tracks(path)
