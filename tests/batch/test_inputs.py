"""Which recordings a batch runs, under which names and configurations (no Ray needed)."""

import argparse
import json

import pytest

from detta_studio.batch.inputs import check_outside, find_recordings, item_configs
from detta_studio.pipeline_options import add_pipeline_arguments
from detta_studio.errors import DettaError


def batch_flags(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_pipeline_arguments(parser)
    return parser.parse_args(list(argv))


@pytest.fixture
def recordings(tmp_path):
    folder = tmp_path / "data"
    (folder / "day2").mkdir(parents=True)
    for name in ("b.mcap", "a.mcap", "day2/c.mcap", "notes.txt.bak"):
        (folder / name).write_bytes(b"x")
    return folder


def test_folder_glob_and_text_manifest(recordings, tmp_path):
    assert [i.name for i in find_recordings([str(recordings)])] == ["a", "b"]  # sorted, *.mcap only, not recursive
    assert [i.name for i in find_recordings([str(recordings / "**" / "*.mcap")])] == ["a", "b", "c"]
    manifest = recordings / "list.txt"
    manifest.write_text("# today\nday2/c.mcap\n\na.mcap  # the first\n")
    items = find_recordings([str(manifest)])
    assert [(i.name, i.path) for i in items] == [("c", str(recordings / "day2/c.mcap")), ("a", str(recordings / "a.mcap"))]
    with pytest.raises(DettaError, match="matches no file"):
        find_recordings([str(tmp_path / "none-*.mcap")])
    with pytest.raises(DettaError, match="listed twice"):
        find_recordings([str(recordings), str(recordings / "a.mcap")])


def test_json_manifest_options_override_the_batch_flags(recordings):
    manifest = recordings / "batch.json"
    manifest.write_text(json.dumps(["a.mcap", {"path": "day2/c.mcap", "name": "c-strided",
                                               "options": {"stride": 3, "filter": "kalman", "stagger": False,
                                                           "head-options": {"threads": 1}}}]))
    items = find_recordings([str(manifest)])
    configs = item_configs(items, batch_flags("--detector", "depth", "--stride", "2"))
    plain, strided = configs["a"], configs["c-strided"]
    assert plain.detector == strided.detector == "depth"
    assert plain.schedule.head_stride == 2 and plain.filter.kind == "gh" and plain.schedule.stagger
    assert strided.schedule.head_stride == strided.schedule.skeleton_stride == 3
    assert strided.filter.kind == "kalman" and not strided.schedule.stagger and strided.head_options == {"threads": 1}


@pytest.mark.parametrize("entry, message", [
    ({"path": "a.mcap", "options": {"strid": 2}}, "entry 1 .a.: options: unrecognized arguments: --strid"),
    ({"path": "a.mcap", "options": {"filter": "median"}}, "entry 1 .a.: options: .*invalid choice: 'median'"),
    ({"path": "a.mcap", "options": {"stride": 0}}, "entry 1 .a.: strides must be >= 1"),
    ({"path": "a.mcap", "colour": "red"}, "entry 1: unknown field.s. colour"),
    ({"name": "a"}, "entry 1: expected a path"),
])
def test_bad_manifest_entries_name_the_entry(recordings, entry, message):
    manifest = recordings / "bad.json"
    manifest.write_text(json.dumps([entry]))
    with pytest.raises(DettaError, match=message) as error:
        item_configs(find_recordings([str(manifest)]), batch_flags())
    assert str(manifest) in str(error.value)


def test_same_names_and_inputs_inside_the_output_are_refused(recordings, tmp_path):
    other = tmp_path / "other"
    other.mkdir()
    (other / "a.mcap").write_bytes(b"x")
    with pytest.raises(DettaError, match="the same output name 'a'"):
        find_recordings([str(recordings), str(other / "a.mcap")])
    with pytest.raises(DettaError, match="inside the output folder"):
        check_outside(find_recordings([str(recordings)]), recordings)


def test_tasks_declare_a_gpu_share_only_where_the_cluster_has_gpus():
    from detta_studio.batch.cluster import TaskResources

    assert TaskResources(cpus=2).on({"CPU": 8.0, "GPU": 2.0}).options("x")["num_gpus"] == 0.5  # every CPU slot can run
    assert TaskResources().on({"CPU": 2.0}).options("x")["num_gpus"] == 0.0
    assert TaskResources(gpus=1.0).on({"CPU": 8.0, "GPU": 2.0}).options("x")["num_gpus"] == 1.0
    options = TaskResources(cpus=1, memory_mb=1000, retries=2).on({"CPU": 2.0}).options("detta-batch:a")
    assert options == {"name": "detta-batch:a", "num_cpus": 1, "memory": 1000 * 2**20, "num_gpus": 0.0, "max_retries": 2,
                       "retry_exceptions": False}


def test_tasks_give_their_modules_the_threads_of_their_declared_cpus():
    from detta_studio.batch.cluster import TaskResources
    from detta_studio.batch.driver import with_task_threads
    from detta_studio.pipeline import PipelineConfig

    assert [TaskResources(cpus=c).threads for c in (0.5, 1, 1.5, 2)] == [1, 1, 1, 2]
    config = with_task_threads(PipelineConfig(head_options={"backend": "torch"}), 2)
    assert config.head_options == {"backend": "torch", "threads": 2} and config.skeleton_options == {"threads": 2}
    kept = with_task_threads(PipelineConfig(head_options={"threads": 3}, skeleton="mediapipe"), 1)
    assert kept.head_options == {"threads": 3} and kept.skeleton_options == {}  # set by the user; no such option
    assert with_task_threads(PipelineConfig(head="none", skeleton="none"), 2) == PipelineConfig(head="none", skeleton="none")


def test_the_threaded_modules_are_those_whose_options_take_threads():
    from detta_studio.analyze import HEAD_MODULES, SKELETON_MODULES, THREADED_MODULES
    from detta_studio.analyze.blazepose import BlazePoseConfig
    from detta_studio.analyze.googlenet import GoogLeNetConfig
    from detta_studio.analyze.head import BiternionConfig
    from detta_studio.analyze.mediapipe_pose import MediapipeConfig
    from detta_studio.analyze.tinypose import TinyPoseConfig

    configs = {"biternion": BiternionConfig, "blazepose": BlazePoseConfig, "googlenet": GoogLeNetConfig,
               "mediapipe": MediapipeConfig, "tinypose": TinyPoseConfig}
    assert set(HEAD_MODULES) | set(SKELETON_MODULES) == set(configs)  # a new module: say here whether it takes threads
    assert {name for name, config in configs.items() if "threads" in config.__dataclass_fields__} == THREADED_MODULES
