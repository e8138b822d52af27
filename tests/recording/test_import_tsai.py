"""A MOTChallenge folder with a Tsai calibration keeps it, whole, in the imported recording's metadata."""

import shutil

from detta_studio.recording.importers import TSAI_CALIBRATION_KEY, import_motchallenge
from detta_studio.recording.reader import Recording
from detta_studio.recording.tsai import parse_tsai_calibration


def test_calibration_goes_into_the_metadata(tud_campus, shared_data, tmp_path):
    folder = tmp_path / "TUD-Campus"
    shutil.copytree(tud_campus, folder)
    (folder / "calibration").mkdir()
    source = shared_data / "mot15" / "PETS09-S2L1" / "calibration" / "View_001.xml"
    shutil.copy(source, folder / "calibration" / "View_001.xml")
    import_motchallenge(folder, tmp_path / "out.mcap", progress=False)
    with Recording(tmp_path / "out.mcap") as recording:
        text = recording.metadata["detta.recording"][TSAI_CALIBRATION_KEY]
    assert text == source.read_text()
    assert parse_tsai_calibration(text).width == 768
