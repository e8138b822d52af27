"""The batch's one report: a row per recording and the combined metrics, as a table, JSON and Markdown.

Combined MOT scores are TrackEval's combination of the sequences (CLEAR and identity counts summed, HOTA from its
summed per-alpha counts; :func:`detta_studio.evaluate.mot.combine`), never an average of per-recording scores.
PCO and PCKh pool every scored person of every recording (the accumulators' sums merged), raw and filtered.
"""

from __future__ import annotations

from detta_studio.evaluate import mot
from detta_studio.evaluate.quality import format_number
from detta_studio.metrics import OrientationAccumulator, SkeletonAccumulator

MOT_FIELDS = ("MOTA", "IDF1", "HOTA", "MOTP", "TP", "FP", "FN", "IDS", "GT")


def recording_row(name: str, path: str, stats: dict | None, error: str | None) -> dict:
    """One recording's row: ``status`` done / skipped (valid earlier outputs, ``--resume``) / failed (``error``,
    one line); frames, processing seconds and Hz; the task's wall and CPU seconds (``task_s``, ``cpu_s``: reading,
    pipeline, evaluation and outputs); its MOT summary and filtered PCO / mean PCKh when evaluated."""
    if stats is None:
        return {"name": name, "path": path, "status": "failed", "error": error}
    evaluation = stats.get("evaluation") or {}
    attributes = evaluation.get("attributes") or {}
    head = (attributes.get("head") or {}).get("filtered") or {}
    skeleton = (attributes.get("skeleton") or {}).get("filtered") or {}
    motion = evaluation.get("mot")
    return {
        "name": name,
        "path": path,
        "status": "skipped" if stats.get("skipped") else "done",
        "frames": stats["frames"],
        "seconds": stats["seconds"],
        "hz": stats["hz"],
        "task_s": stats["batch"]["usage"]["wall_s"],
        "cpu_s": stats["batch"]["usage"]["cpu_s"],
        "ground_truth": evaluation.get("ground_truth"),
        "mot": None if motion is None else {k: motion[k] for k in MOT_FIELDS},
        "pco": head.get("pco"),
        "pckh": (skeleton.get("pckh") or {}).get("mean"),
        "worker": stats["batch"]["worker"],
    }


def combined_metrics(stats_by_name: dict[str, dict]) -> dict:
    """``{"mot": combined summary or None, "attributes": {"head": {"raw", "filtered"}, "skeleton": {...}}}`` over
    the recordings' stats (those with an evaluation), combined in the order given (floating-point sums depend on
    it: keep one order, e.g. the batch's, for results equal to the digit)."""
    evaluations = {name: s["evaluation"] for name, s in stats_by_name.items() if (s.get("evaluation") or {}).get("ground_truth")}
    sequences = {name: {"raw": mot.raw_from_json(e["mot"]["raw"])} for name, e in evaluations.items() if e.get("mot")}
    pooled: dict = {"head": {}, "skeleton": {}}
    for evaluation in evaluations.values():
        state = evaluation["attributes"]["state"]
        for part, kind in (("head", OrientationAccumulator), ("skeleton", SkeletonAccumulator)):
            for name, accumulator_state in state[part].items():
                if name in pooled[part]:
                    pooled[part][name].merge_state(accumulator_state)
                else:
                    pooled[part][name] = kind.from_state(accumulator_state)
    attributes = {part: {name: a.result() for name, a in accumulators.items()} for part, accumulators in pooled.items()}
    return {
        "mot": mot.strip_raw(mot.combine(sequences)) if sequences else None,
        "mot_sequences": sorted(sequences),
        "attributes": {part: results if any(r["n"] for r in results.values()) else None for part, results in attributes.items()},
    }


def batch_report(rows: list[dict], stats_by_name: dict[str, dict], wall_s: float, cluster: dict, config: dict) -> dict:
    """The whole report (what ``--json`` writes). ``processing_s`` (the pipeline's), ``task_s`` and ``cpu_s`` (the
    tasks' wall and CPU seconds) are summed over the recordings run, not the skipped ones."""
    counts = {status: sum(r["status"] == status for r in rows) for status in ("done", "skipped", "failed")}
    finished = [r for r in rows if r["status"] != "failed"]
    done = [r for r in rows if r["status"] == "done"]
    return {
        "recordings": len(rows),
        **counts,
        "frames": sum(r["frames"] for r in finished),
        "processing_s": sum(r["seconds"] for r in done),
        "task_s": sum(r["task_s"] for r in done),
        "cpu_s": sum(r["cpu_s"] for r in done),
        "wall_s": wall_s,
        "cluster": cluster,
        "rows": rows,
        "combined": combined_metrics(stats_by_name),
        "config": config,
    }


def _cells(row: dict) -> list[str]:
    if row["status"] == "failed":
        return [row["name"], "failed", "", "", "", "", "", "", "", ""]
    motion = row["mot"] or {}
    return [row["name"], row["status"], str(row["frames"]), format_number(row["seconds"]), format_number(row["hz"]),
            format_number(motion.get("MOTA")), format_number(motion.get("IDF1")), format_number(motion.get("HOTA")),
            format_number(row["pco"]), format_number(row["pckh"])]


def _combined_cells(report: dict) -> list[str]:
    combined = report["combined"]
    motion = combined["mot"] or {}
    head = (combined["attributes"]["head"] or {}).get("filtered") or {}
    skeleton = (combined["attributes"]["skeleton"] or {}).get("filtered") or {}
    status = f"{report['done']}+{report['skipped']} ok"
    return ["COMBINED", status, str(report["frames"]), format_number(report["processing_s"]), "",
            format_number(motion.get("MOTA")), format_number(motion.get("IDF1")), format_number(motion.get("HOTA")),
            format_number(head.get("pco")), format_number((skeleton.get("pckh") or {}).get("mean"))]


HEADER = ["recording", "status", "frames", "s", "Hz", "MOTA", "IDF1", "HOTA", "PCO", "PCKh"]
NOTE = ("s: processing seconds of the recording's task; MOTA, IDF1, HOTA (%) combined the TrackEval way (counts summed); "
        "PCO@45° and mean PCKh@0.5 (%) of the filtered attributes, pooled over people")


def format_table(report: dict) -> str:
    """The report as a text table (rows, the combined row, one line per failure, a summary line)."""
    table = [HEADER, *(_cells(r) for r in report["rows"]), _combined_cells(report)]
    widths = [max(len(row[i]) for row in table) for i in range(len(HEADER))]
    lines = ["  ".join(cell.ljust(w) if i < 2 else cell.rjust(w) for i, (cell, w) in enumerate(zip(row, widths))) for row in table]
    lines += [f"failed {r['name']}: {r['error']}" for r in report["rows"] if r["status"] == "failed"]
    lines.append(NOTE)
    if report["task_s"] > 0:
        lines.append(f"the tasks' CPU time / wall time: {report['cpu_s'] / report['task_s']:.2f} "
                     f"(CPUs declared per task: {report['cluster']['per_task']['num_cpus']:g})")
    lines.append(f"{report['recordings']} recordings: {report['done']} done, {report['skipped']} skipped (valid outputs), "
                 f"{report['failed']} failed; {report['frames']} frames; {report['wall_s']:.1f} s wall")
    return "\n".join(lines)


def format_markdown(report: dict) -> str:
    """The report as a Markdown table with the same rows."""
    table = [HEADER, *(_cells(r) for r in report["rows"]), _combined_cells(report)]
    lines = ["| " + " | ".join(row) + " |" for row in table]
    lines.insert(1, "|" + "---|" * len(HEADER))
    lines.append("")
    lines += [f"- failed **{r['name']}**: {r['error']}" for r in report["rows"] if r["status"] == "failed"]
    lines.append(f"\n{NOTE}. {report['recordings']} recordings: {report['done']} done, {report['skipped']} skipped, "
                 f"{report['failed']} failed; {report['frames']} frames; {report['wall_s']:.1f} s wall.")
    return "\n".join(lines) + "\n"
