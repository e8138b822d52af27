"""A run's report as one self-contained HTML page: no request leaves the file (styles, script and data inline,
frame thumbnails as JPEG data URIs).

The page holds the run summary (:func:`detta_studio.report.summary.run_summary`) as JSON and draws it with the
studio's own plotting module (``web/studio/plots.js``, inlined whole) as SVG: configuration, per-stage timing,
tracking scores, raw-vs-filtered tables, per-track curves and error histograms; plus thumbnails of frames with the
overlays (the results file's ``/detta/annotated_image``, or drawn from its channels where it has none).
"""

from __future__ import annotations

import base64
import html
import json
import os
from pathlib import Path

import cv2
import numpy as np

from annotator.app import WEB_DIR
from detta_studio.errors import DettaError
from detta_studio.files import atomic_output
from detta_studio.recording import channels
from detta_studio.recording.reader import Recording
from detta_studio.recording.results import annotated_rgb, frame_annotations, read_results
from detta_studio.report.summary import run_summary

WEB_STUDIO = WEB_DIR / "studio"
THUMBNAILS = 6
THUMBNAIL_WIDTH_PX = 320


def frame_thumbnails(results_path: str | os.PathLike, count: int = THUMBNAILS, width: int = THUMBNAIL_WIDTH_PX) -> list[tuple[int, str]]:
    """(frame index, JPEG data URI) of ``count`` frames spread over the run, with the overlays drawn in: the results
    file's ``/detta/annotated_image``, or, where it has none (a real-time run's), drawn here from its channels."""
    with Recording(results_path) as probe:
        drawn = probe.has_topic(channels.ANNOTATED_IMAGE)
        topic = channels.ANNOTATED_IMAGE if drawn else probe.image_topic
        stored = None if drawn else read_results(probe)
    thumbnails = []
    with Recording(results_path, image_topic=topic, depth_topic="") as images:
        total = len(images)
        for index in sorted({int(i) for i in np.linspace(0, max(total - 1, 0), min(count, total))}):
            frame = images.frame(index)
            rgb = frame.rgb if stored is None else annotated_rgb(frame.rgb, *frame_annotations(stored.result(frame)))
            height = max(1, round(rgb.shape[0] * width / rgb.shape[1]))
            small = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
            ok, encoded = cv2.imencode(".jpg", np.ascontiguousarray(small[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, 82])
            if ok:
                thumbnails.append((index, "data:image/jpeg;base64," + base64.b64encode(encoded.tobytes()).decode("ascii")))
    return thumbnails


def _script_text(text: str) -> str:
    """``text`` safe inside a <script> element (no ``</script>`` can end it early)."""
    return text.replace("</", "<\\/")


def render_report(results_path: str | os.PathLike, stats: dict | None = None) -> str:
    """The report page of a results MCAP as an HTML string. ``stats``: the run's stats JSON for results files that
    do not carry them."""
    plots = (WEB_STUDIO / "plots.js").read_text()
    styles = (WEB_STUDIO / "studio.css").read_text()
    summary = run_summary(results_path, stats)
    name = html.escape(Path(results_path).name)
    source = html.escape(summary["source"].get("source_recording", "?"))
    figures = "".join(f'<figure><img src="{uri}" alt="frame {index}"><figcaption>frame {index}</figcaption></figure>'
                      for index, uri in frame_thumbnails(results_path))
    return f"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{name} · DetTA run report</title>
<style>
{styles}
.thumbnails {{ display: flex; flex-wrap: wrap; gap: 0.6em; }}
.thumbnails figure {{ margin: 0; background: #fff; padding: 0.3em; border: 1px solid #dde1e6; }}
.thumbnails figcaption {{ font-size: 0.85em; color: #5c677d; }}
</style>
</head>
<body>
<header><h1>DetTA run report</h1><span>{name}</span></header>
<main>
<p>Results of <code>{source}</code>: {summary["frames"]} frames, {summary["duration_s"]:.1f} s,
{summary["width"]}×{summary["height"]} px. Raw observations blue, filtered purple, ground truth green.</p>
<section class="run-section frames"><h3>Frames with the overlays</h3><div class="thumbnails">{figures}</div></section>
<div id="run"><p>The plots need JavaScript.</p></div>
</main>
<script type="application/json" id="summary">{_script_text(json.dumps(summary))}</script>
<script type="module">
{_script_text(plots)}
renderRun(document.getElementById("run"), JSON.parse(document.getElementById("summary").textContent), {{ maxTracks: 1000 }});
</script>
</body>
</html>
"""


def write_report(results_path: str | os.PathLike, out: str | os.PathLike, stats: dict | None = None) -> Path:
    """Writes the report of ``results_path`` to ``out`` (atomically); refuses to overwrite the results file."""
    out = Path(out)
    if out.resolve() == Path(results_path).resolve():
        raise DettaError(f"--out {out}: is the results file itself")
    page = render_report(results_path, stats)
    with atomic_output(out) as temporary:
        temporary.write_text(page, encoding="utf-8")
    return out
