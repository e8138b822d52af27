"""``detta batch`` and ``detta bench tracking`` score the same tracking: over TUD-Campus and PETS09-S2L1 (imported,
public detections replayed, frames decoded from the recording), the batch's combined MOT row equals the bench's
combined row, field by field. Both give ``online`` the frames (it reads colour histograms from them), the batch
through a pipeline run over the imported recordings, the bench from the sequence folders and video directly."""

import argparse
import json
import shutil

from detta_studio.bench import tracking
from detta_studio.cli import main


def test_batch_mot_scores_equal_bench_tracking(shared_data, tud_recording, pets_recording, pets_video, tmp_path):
    folder = tmp_path / "in"
    folder.mkdir()
    shutil.copy(tud_recording, folder / "TUD-Campus.mcap")
    shutil.copy(pets_recording, folder / "PETS09-S2L1.mcap")
    report_path = tmp_path / "report.json"
    assert main(["batch", str(folder), "--out", str(tmp_path / "out"), "--workers", "1", "--detector", "replay",
                 "--tracker", "online", "--head", "none", "--skeleton", "none", "--evaluate", "--no-progress",
                 "--json", str(report_path)]) == 0
    batch = json.loads(report_path.read_text())["combined"]["mot"]
    parser = argparse.ArgumentParser()
    tracking.add_arguments(parser)
    bench_args = parser.parse_args(["--data", str(shared_data / "mot15"), "--seqs", "TUD-Campus,PETS09-S2L1",
                                    "--pets-video", str(pets_video), "--trackers", "online", "--repeats", "1",
                                    "--no-progress"])
    bench = tracking.run(bench_args)["combined"]["online"]
    compared = [key for key in bench if key != "fps"]
    assert {"MOTA", "IDF1", "HOTA", "IDS", "FP", "FN", "MOTP"} <= set(compared) <= batch.keys()
    assert {key: batch[key] for key in compared} == {key: bench[key] for key in compared}
