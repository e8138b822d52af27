"""``detta batch`` and ``detta sweep --engine ray`` on a real local Ray cluster this module starts (2 CPUs).

Short synthetic recordings (2 s, 2 people) are rendered once per session, with one corrupt file beside them. The
batch drivers run in this process (joining the module's cluster) or as ``detta`` subprocesses that join it with
``--address``, like a user's second terminal: a worker is killed with SIGKILL mid-task, a batch is interrupted
with SIGINT and resumed.
"""

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import psutil
import pytest

from detta_studio.batch.cluster import connected
from detta_studio.batch.driver import TASK_PREFIX, with_task_threads
from detta_studio.batch.task import RESULTS_FILE, STATS_FILE, RecordingJob, finished_outputs, partial_outputs
from detta_studio.cli import main
from detta_studio.evaluate import mot
from detta_studio.pipeline import ScheduleConfig
from detta_studio.recording import channels
from detta_studio.recording.reader import Recording

PROJECT = Path(__file__).resolve().parents[2]
PIPELINE = ["--detector", "depth", "--tracker", "online", "--skeleton", "none", "--no-progress"]
LIGHT = [*PIPELINE, "--head", "none"]  # no analysis module: the workers start faster
GOOD = ("seed1", "seed2", "seed3")


@pytest.fixture(scope="session")
def long_batch(tmp_path_factory) -> Path:
    """Three 8 s synthetic recordings (2 people each): tasks long enough that a Ctrl-C after the first one ends
    finds the second still running (the 2 s ones can all end within one of the driver's waits)."""
    from detta_studio.synthetic import SceneConfig, write_synthetic_recording

    folder = tmp_path_factory.mktemp("long-batch-inputs")
    for seed, name in enumerate(GOOD, 1):
        write_synthetic_recording(folder / f"{name}.mcap", SceneConfig(seed=seed, duration_s=8.0, people=2), progress=False)
    return folder


@pytest.fixture(scope="session")
def synthetic_batch(tmp_path_factory) -> Path:
    """A folder of three 2 s synthetic recordings (2 people each) and ``corrupt.mcap`` (one of them cut short)."""
    from detta_studio.synthetic import SceneConfig, write_synthetic_recording

    folder = tmp_path_factory.mktemp("batch-inputs")
    for seed, name in enumerate(GOOD, 1):
        write_synthetic_recording(folder / f"{name}.mcap", SceneConfig(seed=seed, duration_s=2.0, people=2), progress=False)
    data = (folder / "seed1.mcap").read_bytes()
    (folder / "corrupt.mcap").write_bytes(data[: len(data) // 2])
    return folder


@pytest.fixture(scope="module")
def ray_cluster() -> str:
    """A local Ray cluster with 2 CPUs, started by :func:`connected` like ``detta batch --workers 2``; yields the
    address other processes join it at."""
    import ray

    with connected(workers=2) as resources:
        assert resources["CPU"] == 2
        yield ray.get_runtime_context().gcs_address


def with_project_path(env: dict) -> dict:
    """``env`` with this checkout first on PYTHONPATH."""
    return {**env, "PYTHONPATH": str(PROJECT) + os.pathsep + env.get("PYTHONPATH", "")}


def detta(*argv: str, env: dict | None = None, **popen) -> subprocess.Popen:
    """``python -m detta_studio ARGV`` from this checkout, as a subprocess (``env``: default this process's)."""
    return subprocess.Popen([sys.executable, "-m", "detta_studio", *argv], env=with_project_path(env or dict(os.environ)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)


def output_files(out: Path) -> dict[str, list[str]]:
    return {folder.name: sorted(p.name for p in folder.iterdir()) for folder in sorted(out.iterdir()) if folder.is_dir()}


def job_of(out: Path, name: str, recording: Path, evaluate: bool = False, cpus: int = 1, **flags) -> RecordingJob:
    """The job ``detta batch`` runs for one recording with PIPELINE's flags (and ``--evaluate``), as a task of
    ``cpus`` CPUs."""
    from detta_studio.pipeline import PipelineConfig

    config = with_task_threads(PipelineConfig(detector="depth", tracker="online", skeleton="none", **flags), cpus)
    return RecordingJob(name, str(recording), config, str(out / name), evaluate)


def test_batch_reports_a_corrupt_recording_and_completes_the_others(ray_cluster, synthetic_batch, tmp_path):
    manifest = tmp_path / "batch.json"
    entries = [str(synthetic_batch / f"{name}.mcap") for name in GOOD]
    entries[1] = {"path": entries[1], "name": "seed2-stride2", "options": {"stride": 2}}
    manifest.write_text(json.dumps([*entries, str(synthetic_batch / "corrupt.mcap")]))
    out, report_path, markdown = tmp_path / "out", tmp_path / "report.json", tmp_path / "report.md"
    status = main(["batch", str(manifest), "--out", str(out), *PIPELINE, "--evaluate", "--json", str(report_path),
                   "--md", str(markdown)])
    assert status == 1  # a recording failed
    report = json.loads(report_path.read_text())
    assert (report["recordings"], report["done"], report["failed"]) == (4, 3, 1)
    failed = [row for row in report["rows"] if row["status"] == "failed"]
    assert [row["name"] for row in failed] == ["corrupt"]
    assert "corrupt.mcap" in failed[0]["error"] and "\n" not in failed[0]["error"]
    names = ["seed1", "seed2-stride2", "seed3"]
    assert output_files(out) == {name: [RESULTS_FILE, STATS_FILE] for name in names}  # nothing for the corrupt one
    stats = {name: json.loads((out / name / STATS_FILE).read_text()) for name in names}
    assert stats["seed2-stride2"]["config"]["schedule"]["head_stride"] == 2 and stats["seed1"]["config"]["schedule"]["head_stride"] == 1
    assert all(s["config"]["head_options"] == {"threads": 1} for s in stats.values())  # the task's 1 declared CPU
    for row in report["rows"][:3]:  # each task's own clocks, CPU time within the task's time and the threads' share
        assert 0 < row["seconds"] < row["task_s"] and 0 < row["cpu_s"] < 1.5 * row["task_s"]
    assert report["cpu_s"] == pytest.approx(sum(row["cpu_s"] for row in report["rows"][:3]))
    for name in names:
        flags = {"schedule": ScheduleConfig(head_stride=2, skeleton_stride=2)} if name == "seed2-stride2" else {}
        assert finished_outputs(job_of(out, name, synthetic_batch / f"{name.split('-')[0]}.mcap", True, **flags)) is not None

    # The combined MOT row is TrackEval's combination of the sequences, scored again here from the results files.
    sequences = {}
    for name in names:
        with Recording(out / name / RESULTS_FILE) as results:
            tracks = {int(m["frame"]): channels.decode_tracks(m) for m in results.json_messages(channels.TRACKS)}
            sequences[name] = (results.ground_truth(), tracks, len(results))
    expected = mot.evaluate(sequences)
    combined = report["combined"]["mot"]
    assert combined == expected["combined"]
    assert combined["TP"] == sum(row["mot"]["TP"] for row in report["rows"] if row.get("mot"))
    # PCO pooled over every scored head of every recording.
    heads = [s["evaluation"]["attributes"]["head"]["filtered"] for s in stats.values()]
    pooled = report["combined"]["attributes"]["head"]["filtered"]
    assert pooled["n"] == sum(h["n"] for h in heads) > 0
    assert pooled["pco"] == pytest.approx(sum(h["pco"] * h["n"] for h in heads) / pooled["n"])
    assert "| COMBINED |" in markdown.read_text() and "failed **corrupt**" in markdown.read_text()


def running_batch_workers(prefix: str = TASK_PREFIX) -> dict[int, str]:
    """pid → recording name of the workers of this module's cluster (descendants of this process, which started it)
    now running a batch task: their process title is ray::<task name>."""
    workers = {}
    for process in psutil.process_iter(["pid", "cmdline"]):
        command = process.info["cmdline"] or []
        if command and command[0].startswith("ray::" + prefix):
            try:
                ours = os.getpid() in {parent.pid for parent in process.parents()}
            except psutil.NoSuchProcess:
                continue
            if ours:
                workers[process.info["pid"]] = command[0][len("ray::" + prefix):]
    return workers


def test_a_worker_killed_mid_task_is_retried_without_partial_or_duplicate_outputs(ray_cluster, synthetic_batch, tmp_path):
    out, report_path = tmp_path / "out", tmp_path / "report.json"
    batch = detta("batch", str(synthetic_batch / "seed*.mcap"), "--out", str(out), "--address", ray_cluster, *LIGHT,
                  "--json", str(report_path))
    deadline = time.monotonic() + 120
    while not (workers := running_batch_workers()) and time.monotonic() < deadline and batch.poll() is None:
        time.sleep(0.05)
    assert workers, f"no batch task seen running: {batch.communicate()}"
    victim, victim_recording = next(iter(workers.items()))
    os.kill(victim, signal.SIGKILL)
    stdout, stderr = batch.communicate(timeout=300)
    assert batch.returncode == 0, stderr
    report = json.loads(report_path.read_text())
    assert report["done"] == len(GOOD) and [row["name"] for row in report["rows"]] == list(GOOD)
    assert output_files(out) == {name: [RESULTS_FILE, STATS_FILE] for name in GOOD}  # no temporary leftovers
    retried = json.loads((out / victim_recording / STATS_FILE).read_text())
    assert retried["batch"]["worker"]["pid"] != victim  # another worker did it again
    assert finished_outputs(job_of(out, victim_recording, synthetic_batch / f"{victim_recording}.mcap", head="none")) is not None
    assert f"{victim_recording}" in stdout and f"{len(GOOD)} done" in stdout


def test_an_interrupted_batch_leaves_complete_outputs_and_resumes(ray_cluster, long_batch, tmp_path):
    out = tmp_path / "out"
    # Each task declares both CPUs of the cluster, so the recordings run one after the other: when the first is
    # complete, the others are not.
    flags = ["--out", str(out), "--address", ray_cluster, "--cpus-per-task", "2", *LIGHT]
    batch = detta("batch", str(long_batch / "seed*.mcap"), *flags, start_new_session=True)
    deadline = time.monotonic() + 180
    while not list(out.glob(f"*/{STATS_FILE}")) and time.monotonic() < deadline and batch.poll() is None:
        time.sleep(0.05)
    os.killpg(batch.pid, signal.SIGINT)  # Ctrl-C in the batch's terminal
    _, stderr = batch.communicate(timeout=120)
    assert batch.returncode == 130, stderr
    assert not running_batch_workers(), "the interrupted tasks were not cancelled"
    complete = set()
    for folder in out.iterdir():
        assert not partial_outputs(folder)
        assert finished_outputs(job_of(out, folder.name, long_batch / f"{folder.name}.mcap", head="none")) is not None
        complete.add(folder.name)
    assert 1 <= len(complete) < len(GOOD), f"interrupt landed too late to test (complete: {complete})"
    kept = {name: (out / name / RESULTS_FILE).stat().st_mtime_ns for name in complete}

    report_path = tmp_path / "report.json"
    assert main(["batch", str(long_batch / "seed*.mcap"), *flags, "--resume", "--json", str(report_path)]) == 0
    report = json.loads(report_path.read_text())
    assert {row["name"] for row in report["rows"] if row["status"] == "skipped"} == complete
    assert {row["name"] for row in report["rows"] if row["status"] == "done"} == set(GOOD) - complete
    assert {name: (out / name / RESULTS_FILE).stat().st_mtime_ns for name in complete} == kept  # not rewritten
    assert output_files(out) == {name: [RESULTS_FILE, STATS_FILE] for name in GOOD}

    # A results file that no longer matches its stats is not valid: --resume runs that recording again.
    damaged = sorted(complete)[0]
    with open(out / damaged / RESULTS_FILE, "ab") as stream:
        stream.write(b"\0")
    assert main(["batch", str(long_batch / "seed*.mcap"), *flags, "--resume", "--json", str(report_path)]) == 0
    report = json.loads(report_path.read_text())
    assert [row["name"] for row in report["rows"] if row["status"] == "done"] == [damaged]


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@dataclass
class HeadNode:
    """A Ray head node ``ray start --head --block`` runs (``process``); ``env``: what a driver on this machine
    needs to join it (its temp folder, where ``auto`` finds it, and its authentication token)."""

    process: subprocess.Popen
    env: dict
    client_port: int


HEAD_RESOURCE = "detta_test_head"
"""A custom resource only the head node has: a batch that reports it ran on that cluster, not on a new local one."""


@pytest.fixture(scope="module")
def head_node() -> HeadNode:
    """A head node of 2 CPUs with a Ray Client server, as a user's ``ray start --head`` (token authentication with
    a token of its own, its own temp folder, workers at this process's priority); stopped at the end."""
    temp = Path(tempfile.mkdtemp(prefix="ray-head-", dir="/tmp"))  # short: Ray's socket paths must stay < 108 characters
    env = {key: value for key, value in os.environ.items() if key != "RAY_ADDRESS"}
    env |= {"RAY_TMPDIR": str(temp), "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(16),
            "RAY_USAGE_STATS_ENABLED": "0"}
    client_port = free_port()
    command = [str(Path(sys.executable).with_name("ray")), "start", "--head", "--block", "--port", str(free_port()),
               "--ray-client-server-port", str(client_port), "--num-cpus", "2", "--resources", json.dumps({HEAD_RESOURCE: 1}),
               "--include-dashboard", "false", "--disable-usage-stats"]
    log = open(temp / "head.log", "w")
    process = subprocess.Popen(command, env=with_project_path(env | {"RAY_worker_niceness": "0"}), stdout=log,
                               stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 180
        while not (temp / "ray" / "ray_current_cluster").is_file() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert process.poll() is None and (temp / "ray" / "ray_current_cluster").is_file(), (temp / "head.log").read_text()
        yield HeadNode(process, env, client_port)
    finally:
        process.terminate()  # ray start --block stops the node's processes on SIGTERM
        process.wait(timeout=120)
        log.close()
        shutil.rmtree(temp, ignore_errors=True)


def test_batch_joins_a_running_cluster_with_auto_and_with_ray_client(head_node, synthetic_batch, tmp_path):
    """``--address auto`` (found through the head's temp folder, as on the head's machine) and ``--address
    ray://127.0.0.1:PORT`` (Ray Client), both at once: each batch runs on the head's cluster."""
    addresses = {"auto": "auto", "client": f"ray://127.0.0.1:{head_node.client_port}"}
    batches = {name: detta("batch", str(synthetic_batch / "seed1.mcap"), "--out", str(tmp_path / name), "--address", address,
                           *LIGHT, "--json", str(tmp_path / f"{name}.json"), env=head_node.env)
               for name, address in addresses.items()}
    for name, batch in batches.items():
        _, stderr = batch.communicate(timeout=600)
        assert batch.returncode == 0, f"{name}: {stderr}"
        report = json.loads((tmp_path / f"{name}.json").read_text())
        assert report["cluster"]["address"] == addresses[name] and report["cluster"]["nodes"] == 1
        assert report["cluster"]["resources"][HEAD_RESOURCE] == 1 and report["cluster"]["resources"]["CPU"] == 2
        assert report["done"] == 1 and output_files(tmp_path / name) == {"seed1": [RESULTS_FILE, STATS_FILE]}
        assert finished_outputs(job_of(tmp_path / name, "seed1", synthetic_batch / "seed1.mcap", head="none")) is not None


def test_ray_sweep_equals_the_local_sweep(ray_cluster, shared_data, tmp_path):
    if not (shared_data / "penn_action" / "labels").is_dir():
        pytest.skip(f"{shared_data}/penn_action is absent")
    common = ["sweep", "gh", "--attribute", "wrist", "--clips", "12", "--h", "0.0", "0.02", "0.2", "--stride", "2"]
    assert main([*common, "--out", str(tmp_path / "local.png"), "--json", str(tmp_path / "local.json")]) == 0
    assert main([*common, "--out", str(tmp_path / "ray.png"), "--json", str(tmp_path / "ray.json"), "--engine", "ray"]) == 0
    local, distributed = (json.loads((tmp_path / f"{name}.json").read_text()) for name in ("local", "ray"))
    assert len(local["first"]) == 11 and distributed == local


def test_batch_mot_scores_equal_detta_track(ray_cluster, tud_recording, tmp_path):
    """TUD-Campus imported, public detections replayed, online tracker: the batch's combined MOT row equals, every
    field, the scores of the same tracker over the same recording's frames scored the TrackEval way (what
    ``detta track`` prints). The batch against ``detta bench tracking``: test_batch_bench_parity.py."""
    from detta_studio.evaluate import mot
    from detta_studio.recording.reader import Recording
    from detta_studio.runs.tracking import track_recording

    folder = tmp_path / "in"
    folder.mkdir()
    shutil.copy(tud_recording, folder / "TUD-Campus.mcap")
    report_path = tmp_path / "report.json"
    assert main(["batch", str(folder), "--out", str(tmp_path / "out"), "--detector", "replay", "--tracker", "online",
                 "--head", "none", "--skeleton", "none", "--evaluate", "--no-progress", "--json", str(report_path)]) == 0
    batch = json.loads(report_path.read_text())["combined"]["mot"]
    with Recording(tud_recording) as recording:
        run = track_recording(recording, "replay", "online", progress=False)
        reference = mot.evaluate({"TUD-Campus": (recording.ground_truth(), run.tracks, len(recording))})["combined"]
    assert {key: batch[key] for key in reference if key in batch} == {key: reference[key] for key in reference if key in batch}
    assert {"MOTA", "IDF1", "HOTA", "IDS"} <= batch.keys() & reference.keys()