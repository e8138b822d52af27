"""The Rerun sink, configured as ``--serve`` configures it, streams to a Rerun gRPC server while a real-time run
goes (not only when it ends): a real ``rerun`` process receives it and saves what arrives to an .rrd as it comes."""

from __future__ import annotations

import re
import signal
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np

from detta_studio.live.realtime import RealtimeConfig, run_realtime
from detta_studio.live.sources import RecordingSource
from detta_studio.pipeline import PipelineConfig
from detta_studio.recording.reader import Recording
from detta_studio.viz.options import LIVE_FLUSH_S
from detta_studio.viz.ports import free_port, wait_until_listening
from detta_studio.viz.rerun_sink import RerunConfig, RerunSink
from detta_studio.viz.rerun_viewer import analytics_off_environment, rerun_binary


class _FileSizes:
    """A sink after the Rerun sink: the size of the receiver's .rrd after each frame."""

    def __init__(self, path: Path) -> None:
        self.path, self.sizes = path, []

    def write(self, result) -> None:
        self.sizes.append(self.path.stat().st_size if self.path.exists() else 0)


def test_the_served_rerun_sink_streams_during_the_run(small_scene: Path, tmp_path: Path) -> None:
    port, saved = free_port(), tmp_path / "received.rrd"
    receiver = subprocess.Popen([str(rerun_binary()), "--bind", "127.0.0.1", "--port", str(port), "--save", str(saved)],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                env=analytics_off_environment(tmp_path / "config"))
    try:
        assert wait_until_listening(port, 30, lambda: receiver.poll() is None)
        sink = RerunSink.open(None, f"rerun+http://127.0.0.1:{port}/proxy", replace(RerunConfig(), flush_interval_s=LIVE_FLUSH_S))
        sizes = _FileSizes(saved)
        config = PipelineConfig(tracker="gt", head="none", skeleton="none")
        with Recording(small_scene) as recording:
            _, live = run_realtime(RecordingSource(small_scene, depth=False), config, RealtimeConfig(), [sink, sizes], recording,
                                   announce=lambda line: None)
        before_close = sizes.sizes[-1]
        sink.close()
    finally:
        receiver.send_signal(signal.SIGINT)  # Ctrl-C: the receiver finishes its .rrd
        try:
            receiver.wait(timeout=30)
        finally:
            receiver.kill()
    frames = live.to_json()["frames"]
    assert frames > 10
    # Frames are sent at least every LIVE_FLUSH_S (every frame at the scene's rate): the receiver's file grows while
    # the run still goes, on most frames, not once a second.
    growths = int((np.diff(sizes.sizes[:-1]) > 0).sum())
    assert growths >= frames // 3
    assert saved.stat().st_size >= before_close > 0
    printed = subprocess.run([str(rerun_binary()), "rrd", "print", str(saved)], capture_output=True, text=True, timeout=60,
                             env=analytics_off_environment(tmp_path / "config"))
    assert printed.returncode == 0, printed.stderr
    images = sum(int(match) for match in re.findall(r"with (\d+) rows .* - /camera/image - data columns: \[.*EncodedImage", printed.stdout))
    assert images == frames  # every frame's image reached the receiver
