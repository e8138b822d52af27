"""The malformed-input corpus: every command, bad files and odd paths, run as a user runs them (a subprocess).

Each case gets a fresh folder holding copies of the inputs it names (built once by :func:`corpus`, nothing is
committed) and runs ``python -m detta_studio ARGS`` there. It must end with a non-zero exit (or, for a documented
warning, exit 0), print exactly one line on stderr naming the file or field, no traceback, leave every input
byte-identical (FIFOs and devices still what they were) and no ``.tmp-*`` file behind. No case names a path
outside its folder, so even a broken guard cannot touch the machine's own files (e.g. /dev/null). The cases run
four at a time.
``docs/data-safety.md`` gives the totals.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
WIDTH, HEIGHT, FRAMES = 64, 48, 12


@dataclass(frozen=True)
class Case:
    """One malformed input. ``argv``: the command line after ``detta``. ``says``: what the stderr line must contain
    (the file or field). ``inputs``: corpus entries copied into the case's folder. ``links``: (kind, name, target)
    with kind ``hardlink``, ``symlink``, ``fifo`` or ``device`` (target unused; a character device like /dev/null
    made in the folder when allowed, else a symlink to /dev/null: a broken guard then replaces only the folder's
    entry). ``warning``: exit 0 with one warning line is the documented outcome; ``outputs`` are the files it may
    then write."""

    name: str
    argv: tuple[str, ...]
    says: str
    inputs: tuple[str, ...] = ()
    links: tuple[tuple[str, str, str], ...] = ()
    warning: bool = False
    outputs: tuple[str, ...] = ()


GOOD = ("good.mcap",)
CASES = [
    # -- outputs that name an input, or are not regular files: refused before anything is written
    Case("run-out-is-input", ("run", "good.mcap", "--out", "good.mcap"), "is the input good.mcap", GOOD),
    Case("run-out-hard-link", ("run", "good.mcap", "--out", "hard.mcap"), "is the input good.mcap", GOOD, (("hardlink", "hard.mcap", "good.mcap"),)),
    Case("run-out-symlink", ("run", "good.mcap", "--out", "sym.mcap"), "is the input good.mcap", GOOD, (("symlink", "sym.mcap", "good.mcap"),)),
    Case("run-json-is-input", ("run", "good.mcap", "--out", "r.mcap", "--json", "good.mcap"), "--json good.mcap", GOOD),
    Case("track-out-is-input", ("track", "good.mcap", "--out", "good.mcap"), "--out good.mcap", GOOD),
    Case("track-results-is-input", ("track", "good.mcap", "--results", "good.mcap"), "--results good.mcap", GOOD),
    Case("track-two-outputs-one-file", ("track", "good.mcap", "--out", "t.txt", "--results", "t.txt"), "the same file as --out", GOOD),
    Case("export-out-is-recording", ("export", "good.mcap", "--db", "good.sqlite", "--format", "mot", "--out", "good.mcap"),
         "is the input good.mcap", ("good.mcap", "good.sqlite")),
    Case("export-out-is-db", ("export", "good.mcap", "--db", "good.sqlite", "--format", "json", "--out", "good.sqlite"),
         "is the input good.sqlite", ("good.mcap", "good.sqlite")),
    Case("eval-mot-json-is-tracks", ("eval", "mot", "--gt", "gt.txt", "--tracks", "tracks.txt", "--json", "tracks.txt"),
         "is the input tracks.txt", ("gt.txt", "tracks.txt")),
    Case("import-out-is-video", ("import", "video.mp4", "--out", "video.mp4", "--no-progress"), "is the input video.mp4", ("video.mp4",)),
    Case("import-gt-out-is-recording", ("import-gt", "good.mcap", "gt.txt", "--out", "good.mcap"), "is the input good.mcap", ("good.mcap", "gt.txt")),
    Case("import-gt-db-is-gt-file", ("import-gt", "good.mcap", "gt.txt", "--db", "gt.txt"), "is the input gt.txt", ("good.mcap", "gt.txt")),
    Case("annotate-db-is-recording", ("annotate", "good.mcap", "--db", "good.mcap", "--port", "0"), "is the input good.mcap", GOOD),
    Case("sweep-out-is-source", ("sweep", "gh", "--source", "good.mcap", "--out", "good.mcap"), "is the input good.mcap", GOOD),
    Case("bench-json-is-its-recording", ("bench", "io", "good.mcap", "--json", "good.mcap"), "is the input good.mcap", GOOD),
    Case("train-out-is-coco-file", ("train", "skeleton", "--coco", "notes.txt", "--out", "notes.txt"), "is the input notes.txt", ("notes.txt",)),
    Case("synth-out-is-fifo", ("synth", "--out", "pipe", "--no-progress"), "is a FIFO", (), (("fifo", "pipe", ""),)),
    Case("track-out-is-device", ("track", "good.mcap", "--out", "null"), "is a character device", GOOD, (("device", "null", ""),)),
    Case("run-out-is-folder", ("run", "good.mcap", "--out", "outdir"), "is a folder", ("good.mcap", "outdir")),
    Case("track-out-under-regular-file", ("track", "good.mcap", "--out", "notes.txt/sub/t.txt"), "notes.txt is not a folder", ("good.mcap", "notes.txt")),
    Case("demo-out-is-file", ("demo", "--out", "notes.txt", "--no-serve"), "notes.txt: is a file", ("notes.txt",)),
    # -- recordings that are not what they claim
    Case("info-empty-file", ("info", "empty.mcap"), "empty.mcap: is empty (0 bytes)", ("empty.mcap",)),
    Case("info-garbage", ("info", "garbage.mcap"), "garbage.mcap: not a readable MCAP", ("garbage.mcap",)),
    Case("info-truncated", ("info", "truncated.mcap"), "truncated.mcap", ("truncated.mcap",)),
    Case("info-crc-mismatch", ("info", "flipped-none.mcap"), "CRC mismatch", ("flipped-none.mcap",)),
    Case("track-corrupt-chunk", ("track", "flipped-zstd.mcap", "--no-progress"), "is corrupt", ("flipped-zstd.mcap",)),
    Case("info-folder", ("info", "outdir"), "outdir: is a folder", ("outdir",)),
    Case("info-missing", ("info", "missing.mcap"), "missing.mcap: no such file"),
    Case("info-fifo", ("info", "pipe"), "pipe: is a FIFO", (), (("fifo", "pipe", ""),)),
    Case("track-zero-byte-jpeg", ("track", "zerojpeg.mcap", "--detector", "hog", "--no-progress"), "frame 3", ("zerojpeg.mcap",)),
    Case("run-zero-byte-jpeg", ("run", "zerojpeg.mcap", "--out", "r.mcap", "--head", "none", "--skeleton", "none", "--no-progress"),
         "empty image data", ("zerojpeg.mcap",)),
    Case("run-0x0-raw-image", ("run", "raw00.mcap", "--out", "r.mcap", "--no-progress"), "0x0", ("raw00.mcap",)),
    Case("track-0x0-raw-image", ("track", "raw00.mcap", "--no-progress"), "0x0", ("raw00.mcap",)),
    Case("run-frames-reversed", ("run", "good.mcap", "--out", "r.mcap", "--frames", "10", "5"), "--frames 10 5", GOOD),
    Case("run-frames-beyond-end", ("run", "good.mcap", "--out", "r.mcap", "--frames", "50", "60"), "12 frames", GOOD),
    Case("run-stride-zero", ("run", "good.mcap", "--out", "r.mcap", "--stride", "0"), "stride", GOOD),
    Case("run-head-options-not-object", ("run", "good.mcap", "--out", "r.mcap", "--head-options", "[1]"), "--head-options", GOOD),
    # -- MOTChallenge folders, image folders, videos
    *[Case(f"import-seqinfo-framerate-{rate}", ("import", f"rate_{rate}", "--out", "o.mcap", "--no-progress"), f"frameRate {rate}",
           (f"rate_{rate}",)) for rate in ("0", "nan", "-25", "inf")],
    *[Case(f"import-seqinfo-length-{length}", ("import", f"length_{length}", "--out", "o.mcap", "--no-progress"), f"seqLength {length}",
           (f"length_{length}",)) for length in ("0", "-3")],
    Case("import-seqinfo-width-0", ("import", "width_0", "--out", "o.mcap", "--no-progress"), "imWidth 0", ("width_0",)),
    Case("import-seqinfo-no-framerate", ("import", "no_rate", "--out", "o.mcap", "--no-progress"), "missing field frameRate", ("no_rate",)),
    Case("import-gt-id-1e30", ("import", "big_id", "--out", "o.mcap", "--no-progress"), "gt.txt:1: id 1e+30", ("big_id",)),
    Case("import-gt-huge-box", ("import", "huge_box", "--out", "o.mcap", "--no-progress"), "gt.txt:1: box", ("huge_box",)),
    Case("import-gt-text-row", ("import", "text_row", "--out", "o.mcap", "--no-progress"), "gt.txt:2: not a comma-separated", ("text_row",)),
    Case("import-det-five-columns", ("import", "short_det", "--out", "o.mcap", "--no-progress"), "det.txt:1: expected at least 7", ("short_det",)),
    *[Case(f"import-fps-{fps}", ("import", "images", "--out", "o.mcap", f"--fps={fps}", "--no-progress"), f"--fps {fps}", ("images",))
      for fps in ("-1", "nan", "0", "inf")],
    Case("import-truncated-mp4", ("import", "truncated.mp4", "--out", "o.mcap", "--no-progress"), "truncated.mp4: not a readable video", ("truncated.mp4",)),
    Case("import-empty-folder", ("import", "empty_dir", "--out", "o.mcap", "--no-progress"), "empty_dir: no image files", ("empty_dir",)),
    Case("import-undecodable-image", ("import", "bad_images", "--out", "o.mcap", "--no-progress"), "not a readable image", ("bad_images",)),
    # -- annotation files, databases, results of another recording
    Case("eval-mot-bad-gt-row", ("eval", "mot", "--gt", "gt-text.txt", "--tracks", "tracks.txt"), "gt-text.txt:2", ("gt-text.txt", "tracks.txt")),
    Case("eval-skeleton-missing-file", ("eval", "skeleton", "missing.json"), "missing.json: no such file"),
    Case("annotate-results-of-another-recording", ("annotate", "good.mcap", "--results", "other-results.mcap", "--port", "0"),
         "results of another recording", ("good.mcap", "other-results.mcap")),
    Case("export-db-of-another-recording", ("export", "other.mcap", "--db", "good.sqlite", "--format", "mot", "--out", "gt-out.txt"),
         "holds annotations of good.mcap", ("other.mcap", "good.sqlite")),
    Case("export-missing-db", ("export", "good.mcap", "--db", "missing.sqlite", "--format", "mot", "--out", "gt-out.txt"),
         "missing.sqlite: no such annotation database", GOOD),
    Case("import-gt-huge-box-json", ("import-gt", "good.mcap", "huge-box.json", "--db", "new.sqlite"), "huge-box.json", ("good.mcap", "huge-box.json")),
    Case("import-gt-not-json", ("import-gt", "good.mcap", "broken.json", "--out", "o.mcap"), "broken.json", ("good.mcap", "broken.json")),
    # -- the command line itself
    Case("argparse-unknown-flag", ("info", "good.mcap", "--bogus"), "unrecognized arguments: --bogus", GOOD),
    Case("argparse-missing-arguments", ("run",), "the following arguments are required"),
    Case("argparse-unknown-command", ("bogus",), "invalid choice: 'bogus'"),
    Case("argparse-bad-number", ("import", "images", "--out", "o.mcap", "--fps", "fast"), "--fps: invalid float value", ("images",)),
    # -- documented warnings: the command runs, and says once on stderr what is odd
    Case("track-timestamp-ties-warn", ("track", "odd.mcap", "--out", "odd.txt", "--no-progress"), "odd.mcap: 1 frame(s) logged at the previous",
         ("odd.mcap",), warning=True, outputs=("odd.txt",)),
]


# -- the corpus: tiny inputs written by the project's own writers ---------------------------------------------------
def _image(value: int) -> np.ndarray:
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH]
    return np.stack([(x * 4 + value) % 256, (y * 5) % 256, np.full_like(x, value % 256)], axis=2).astype(np.uint8)


def _write_recording(path: Path, seed: int = 0, times: list[int] | None = None, compression: str = "zstd",
                     truth: bool = True) -> Path:
    from detta_studio.recording import channels
    from detta_studio.recording.writer import McapWriter
    from detta_studio.types import Detections, GroundTruth, Tracks, TrackState

    times = times or [i * 40_000_000 for i in range(FRAMES)]
    with McapWriter(path, compression=compression) as writer:
        for i, t in enumerate(times):
            writer.write_rgb(channels.COLOR, t, _image(7 * i + 100 * seed))
            box = np.array([[5.0 + i, 4.0, 20.0, 36.0]])
            writer.write_json(channels.PUBLIC_DETECTIONS, t, channels.encode_detections(i, t, Detections(box, np.array([0.9]), "public")))
            if truth:
                gt = GroundTruth(Tracks(np.array([1]), box, np.zeros(1, np.int64), np.array([TrackState.CONFIRMED], np.int8)),
                                 np.ones(1), np.zeros(1, bool))
                for topic, message in channels.encode_ground_truth(i, t, gt).items():
                    writer.write_json(topic, t, message)
    return path


def _flip_first_chunk(source: Path, target: Path) -> None:
    from mcap.reader import make_reader

    with open(source, "rb") as stream:
        chunk = make_reader(stream).get_summary().chunk_indexes[0]
    data = bytearray(source.read_bytes())
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle : middle + 64] = bytes(b ^ 0xFF for b in data[middle : middle + 64])
    target.write_bytes(bytes(data))


def _sequence(folder: Path, rate: str = "25", length: str = "3", width: str = str(WIDTH), gt: str | None = None,
              det: str | None = None, rate_line: bool = True) -> None:
    (folder / "img1").mkdir(parents=True)
    for i in range(3):
        cv2.imwrite(str(folder / "img1" / f"{i + 1:06d}.jpg"), _image(i)[:, :, ::-1])
    lines = ["[Sequence]", f"name={folder.name}", "imDir=img1", f"seqLength={length}", f"imWidth={width}", f"imHeight={HEIGHT}", "imExt=.jpg"]
    if rate_line:
        lines.append(f"frameRate={rate}")
    (folder / "seqinfo.ini").write_text("\n".join(lines) + "\n")
    for name, text in (("gt", gt), ("det", det)):
        if text is not None:
            (folder / name).mkdir()
            (folder / name / f"{name}.txt").write_text(text)


def _video(path: Path, frames: int = 10) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25, (WIDTH, HEIGHT))
    for i in range(frames):
        writer.write(_image(9 * i))
    writer.release()


def build_corpus(folder: Path) -> None:
    """Writes every input :data:`CASES` names into ``folder``."""
    from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

    from annotator.formats import RecordingFacts, json_document
    from annotator.model import Annotation
    from annotator.store import AnnotationStore, RecordingIdentity
    from detta_studio.cli import main
    from detta_studio.recording import channels
    from detta_studio.recording.reader import Recording
    from detta_studio.recording.writer import McapWriter

    good = _write_recording(folder / "good.mcap")
    _write_recording(folder / "other.mcap", seed=1)
    assert main(["track", str(folder / "other.mcap"), "--results", str(folder / "other-results.mcap"), "--no-progress"]) == 0
    odd_times = [i * 40_000_000 for i in range(FRAMES)]
    odd_times[10] = odd_times[9]
    _write_recording(folder / "odd.mcap", times=odd_times)
    with Recording(good) as recording:
        AnnotationStore(folder / "good.sqlite", RecordingIdentity.of(recording)).close()
        facts = RecordingFacts.of(recording)
    document = json_document([Annotation(0, 1, (1.0, 2.0, 10.0, 10.0))], facts)
    document["annotations"][0]["box"] = [1, 2, 1e308, 1e308]
    (folder / "huge-box.json").write_text(json.dumps(document))
    (folder / "broken.json").write_text('{"images": [')
    with McapWriter(folder / "zerojpeg.mcap") as writer:
        for i in range(6):
            if i == 3:
                writer.write_compressed_image(channels.COLOR, i * 40_000_000, b"", "jpeg")
            else:
                writer.write_rgb(channels.COLOR, i * 40_000_000, _image(i))
    with McapWriter(folder / "raw00.mcap") as writer:
        for i in range(3):
            writer.write_protobuf(channels.COLOR, i * 40_000_000, RawImage(width=0, height=0, encoding="rgb8", step=0, data=b""))
    (folder / "empty.mcap").write_bytes(b"")
    (folder / "garbage.mcap").write_bytes(np.random.default_rng(0).integers(0, 256, 4096, np.uint8).tobytes())
    (folder / "truncated.mcap").write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    _flip_first_chunk(good, folder / "flipped-zstd.mcap")
    _flip_first_chunk(_write_recording(folder / "uncompressed.mcap", compression="none"), folder / "flipped-none.mcap")
    for rate in ("0", "nan", "-25", "inf"):
        _sequence(folder / f"rate_{rate}", rate=rate)
    for length in ("0", "-3"):
        _sequence(folder / f"length_{length}", length=length)
    _sequence(folder / "width_0", width="0")
    _sequence(folder / "no_rate", rate_line=False)
    _sequence(folder / "big_id", gt="1,1e30,1,2,10,10,1,-1,-1,-1\n")
    _sequence(folder / "huge_box", gt="1,1,1,2,1e308,1e308,1,-1,-1,-1\n")
    _sequence(folder / "text_row", gt="1,1,1,2,10,10,1,-1,-1,-1\nfoo,bar\n")
    _sequence(folder / "short_det", det="1,-1,1,2,10\n")
    (folder / "images").mkdir()
    for i in range(3):
        cv2.imwrite(str(folder / "images" / f"{i:03d}.png"), _image(i))
    (folder / "empty_dir").mkdir()
    (folder / "bad_images").mkdir()
    (folder / "bad_images" / "000.png").write_bytes(b"not an image at all")
    _video(folder / "video.mp4")
    data = (folder / "video.mp4").read_bytes()
    (folder / "truncated.mp4").write_bytes(data[: len(data) // 3])
    (folder / "gt.txt").write_text("".join(f"{i + 1},1,{5 + i},4,20,36,1,-1,-1,-1\n" for i in range(FRAMES)))
    (folder / "gt-text.txt").write_text("1,1,5,4,20,36,1,-1,-1,-1\nthis is not a row\n")
    (folder / "tracks.txt").write_text("".join(f"{i + 1},3,{6 + i},4,20,36,1,-1,-1,-1\n" for i in range(FRAMES)))
    (folder / "notes.txt").write_text("a regular file\n")
    (folder / "outdir").mkdir()


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("corpus")
    build_corpus(folder)
    return folder


# -- running the cases ----------------------------------------------------------------------------------------------
def snapshot(folder: Path) -> dict[str, tuple]:
    """Every entry under ``folder``: kind and content (hash of a regular file's bytes, a symlink's target)."""
    entries = {}
    for path in sorted(folder.rglob("*")):
        mode = path.lstat().st_mode
        relative = str(path.relative_to(folder))
        if stat.S_ISLNK(mode):
            entries[relative] = ("symlink", os.readlink(path))
        elif stat.S_ISREG(mode):
            entries[relative] = ("file", path.lstat().st_ino, hashlib.sha256(path.read_bytes()).hexdigest())
        else:
            entries[relative] = ("other", stat.S_IFMT(mode))
    return entries


@dataclass
class Outcome:
    returncode: int
    stdout: str
    stderr: str
    before: dict
    after: dict


def _prepare(case: Case, corpus: Path, folder: Path) -> None:
    folder.mkdir()
    for name in case.inputs:
        source = corpus / name
        if source.is_dir():
            shutil.copytree(source, folder / name)
        else:
            shutil.copy2(source, folder / name)
    for kind, name, target in case.links:
        if kind == "hardlink":
            os.link(folder / target, folder / name)
        elif kind == "symlink":
            os.symlink(target, folder / name)
        elif kind == "device":
            try:
                os.mknod(folder / name, stat.S_IFCHR | 0o666, os.makedev(1, 3))  # the numbers of /dev/null
            except PermissionError:
                os.symlink("/dev/null", folder / name)
        else:
            os.mkfifo(folder / name)


def _run(case: Case, corpus: Path, root: Path) -> Outcome:
    folder = root / case.name
    _prepare(case, corpus, folder)
    before = snapshot(folder)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-m", "detta_studio", *case.argv], cwd=folder, env=env, capture_output=True,
                          text=True, timeout=300, stdin=subprocess.DEVNULL)
    return Outcome(done.returncode, done.stdout, done.stderr, before, snapshot(folder))


@pytest.fixture(scope="module")
def outcomes(corpus: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Outcome]:
    root = tmp_path_factory.mktemp("cases")
    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = {case.name: pool.submit(_run, case, corpus, root) for case in CASES}
    return {name: future.result() for name, future in futures.items()}


def test_the_corpus_is_large_and_names_are_unique():
    assert len(CASES) >= 40
    assert len({case.name for case in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[case.name for case in CASES])
def test_malformed_input_gets_one_line_and_loses_nothing(case: Case, outcomes: dict[str, Outcome]):
    outcome = outcomes[case.name]
    lines = outcome.stderr.strip().splitlines()
    assert "Traceback" not in outcome.stderr, outcome.stderr
    assert len(lines) == 1, f"expected one line on stderr, got {len(lines)}:\n{outcome.stderr}"
    assert case.says in lines[0], lines[0]
    if case.warning:
        assert outcome.returncode == 0, outcome.stderr
        assert "warning" in lines[0]
    else:
        assert outcome.returncode == 2, f"exit {outcome.returncode}: {outcome.stderr}"
    assert not [name for name in outcome.after if ".tmp-" in name], outcome.after
    kept = {name: entry for name, entry in outcome.after.items() if name not in case.outputs}
    assert kept == outcome.before, "an input changed, vanished, or a file appeared"
