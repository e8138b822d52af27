"""The BiternionNet head module: shipped weights, its three backends, the batched analyze() contract."""

import numpy as np
import pytest

from detta_studio.analyze import HEAD_MODULES, make_head_module
from detta_studio.analyze import head as head_module
from detta_studio.analyze import openvino_cpu
from detta_studio.analyze.head import SHIPPED_WEIGHTS, BiternionConfig, BiternionHead
from detta_studio.analyze.openvino_cpu import cpu_has_bf16
from detta_studio.errors import DettaError
from detta_studio.types import Frame, Tracks
from tests.analyze.people import confirmed_tracks, tud_campus_frames

needs_bf16 = pytest.mark.skipif(not cpu_has_bf16(), reason="this CPU does not compute bfloat16 natively (no bf16 path)")


def _frame(seed=0):
    rng = np.random.default_rng(seed)
    return Frame(0, 0, rng.integers(0, 255, (240, 320, 3), dtype=np.uint8))


@pytest.fixture(scope="module", params=sorted(SHIPPED_WEIGHTS))
def architecture(request):
    return request.param


def test_shipped_weights_are_small_and_say_what_they_were_trained_on(architecture):
    path = SHIPPED_WEIGHTS[architecture]
    assert path.stat().st_size < 5_000_000
    module = BiternionHead(BiternionConfig(architecture=architecture))
    assert module.architecture == architecture
    training = module.training
    assert training["split"]["train_persons"] and training["split"]["val_persons"]
    assert not set(training["split"]["train_persons"]) & set(training["split"]["val_persons"])
    assert {"pco", "mae_deg", "n"} <= set(training["val"])
    assert (path.parent / "MODEL_CARD.md").is_file()


def test_torch_and_onnx_backends_agree(architecture):
    torch_module = make_head_module("biternion", {"architecture": architecture, "backend": "torch"})
    onnx_module = make_head_module("biternion", {"architecture": architecture, "backend": "onnx"})
    crops = np.random.default_rng(1).integers(0, 255, (7, *torch_module.input_hw, 3), dtype=np.uint8)
    yaw_torch, kappa_torch = torch_module.predict_crops(crops)
    yaw_onnx, kappa_onnx = onnx_module.predict_crops(crops)
    assert np.allclose(np.cos(yaw_torch - yaw_onnx), 1.0, atol=1e-5)
    assert np.allclose(kappa_torch, kappa_onnx, atol=1e-4)
    assert onnx_module.name == "head.onnx" and torch_module.name == "head.torch"


def _real_crops(module, tud_campus):
    """The module's crops of the ground-truth people in every 2nd TUD-Campus frame (182 real heads)."""
    return np.concatenate([module.crops(frame, tracks).crops for frame, tracks in tud_campus_frames(tud_campus, range(0, 71, 2))])


def _yaw_difference_deg(yaw, other):
    return np.degrees(np.abs(np.angle(np.exp(1j * (np.asarray(yaw) - other)))))


@needs_bf16
def test_openvino_in_bfloat16_gives_onnx_yaw_to_a_degree_or_two_on_real_crops(architecture, tud_campus):
    onnx_module = make_head_module("biternion", {"architecture": architecture, "backend": "onnx"})
    openvino_module = make_head_module("biternion", {"architecture": architecture, "backend": "openvino"})
    assert openvino_module.name == "head.openvino" and openvino_module.precision == "bf16"
    crops = _real_crops(onnx_module, tud_campus)
    assert len(crops) == 182
    (yaw_onnx, kappa_onnx), (yaw_openvino, kappa_openvino) = onnx_module.predict_crops(crops), openvino_module.predict_crops(crops)
    difference = _yaw_difference_deg(yaw_openvino, yaw_onnx)
    # measured (2026-12-24): mean 0.48 / 0.68 deg, 95th percentile 1.5 / 1.7 deg, one gcpr15 crop 33 deg (fcn / gcpr15)
    assert difference.mean() < 1.0 and np.percentile(difference, 95) < 2.5 and (difference < 5).mean() >= 0.99
    assert 0 < np.abs(difference).max() and np.abs(kappa_openvino - kappa_onnx).max() < 0.1


def test_openvino_in_float32_gives_onnx_outputs_to_float_rounding(architecture, tud_campus):
    onnx_module = make_head_module("biternion", {"architecture": architecture, "backend": "onnx"})
    openvino_module = make_head_module("biternion", {"architecture": architecture, "backend": "openvino", "precision": "f32"})
    assert openvino_module.precision == "f32"
    crops = _real_crops(onnx_module, tud_campus)
    (yaw_onnx, kappa_onnx), (yaw_openvino, kappa_openvino) = onnx_module.predict_crops(crops), openvino_module.predict_crops(crops)
    assert _yaw_difference_deg(yaw_openvino, yaw_onnx).max() < 1e-3 and np.abs(kappa_openvino - kappa_onnx).max() < 1e-4


@needs_bf16
def test_openvino_gives_a_crop_the_same_bits_whatever_the_call_and_the_threads(architecture, tud_campus):
    default = make_head_module("biternion", {"architecture": architecture, "backend": "openvino"})  # every core
    assert default._one_crop_openvino.threads == 1 and default._openvino.threads >= 1
    assert default._one_crop_openvino is not default._openvino
    one_thread = make_head_module("biternion", {"architecture": architecture, "backend": "openvino", "threads": 1})
    assert one_thread._one_crop_openvino is one_thread._openvino and one_thread._openvino.threads == 1
    crops = _real_crops(default, tud_campus)[:24]
    yaw, kappa = default.predict_crops(crops)
    for module, size in ((default, 1), (default, 5), (one_thread, 1), (one_thread, 8), (one_thread, 24)):
        parts = [module.predict_crops(crops[start : start + size]) for start in range(0, len(crops), size)]
        assert np.array_equal(yaw, np.concatenate([y for y, _ in parts])), size
        assert np.array_equal(kappa, np.concatenate([k for _, k in parts])), size


def test_the_default_backend_and_precision_follow_the_cpu():
    module = make_head_module("biternion", {})
    assert (module.backend, module.precision) == (("openvino", "bf16") if cpu_has_bf16() else ("onnx", None))
    assert module.name == f"head.{module.backend}"
    assert make_head_module("biternion", {"precision": "f32"}).backend == "openvino"
    assert make_head_module("biternion", {"backend": "onnx"}).precision is None


def test_a_cpu_without_bfloat16_runs_onnx_by_default_and_refuses_bf16(monkeypatch):
    # the hardware query answered as a CPU without bfloat16 would (e.g. AVX2 only) answer it
    monkeypatch.setattr(openvino_cpu, "cpu_has_bf16", lambda: False)
    monkeypatch.setattr(head_module, "cpu_has_bf16", lambda: False)
    assert head_module.resolved_backend(None, None) == ("onnx", None)
    assert head_module.resolved_backend("openvino", None) == ("openvino", "f32")
    with pytest.raises(DettaError, match=r"^biternion: precision bf16: this CPU does not compute bfloat16 natively; use f32$"):
        make_head_module("biternion", {"backend": "openvino", "precision": "bf16"})


def test_bad_precisions_are_refused_with_one_line(tud_recording, tmp_path, capsys):
    with pytest.raises(DettaError, match=r"^biternion: unknown precision 'f16' \(known: bf16, f32\)$"):
        make_head_module("biternion", {"backend": "openvino", "precision": "f16"})
    for backend in ("onnx", "torch"):
        with pytest.raises(DettaError, match=rf"^biternion: precision is an option of the openvino backend \(backend {backend} computes float32\)$"):
            make_head_module("biternion", {"backend": backend, "precision": "f32"})
    from detta_studio.cli import main

    out = tmp_path / "results.mcap"
    assert main(["run", str(tud_recording), "--out", str(out), "--tracker", "gt", "--skeleton", "none", "--no-progress",
                 "--head-options", '{"backend": "onnx", "precision": "bf16"}']) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert error == ["detta run: error: biternion: precision is an option of the openvino backend (backend onnx computes float32)"]
    assert not out.exists()


def test_analyze_returns_rows_for_usable_tracks_in_order_and_reasons_for_the_rest():
    module = make_head_module("biternion", {})
    boxes = [[40, 20, 40, 100], [-1000, 0, 40, 100], [200, 60, 60, 160], [10, 10, 2, 5], [np.nan, 0, 10, 10],
             [300, 200, 40, 100]]  # partly outside (bottom right)
    head = module.analyze(_frame(), confirmed_tracks(boxes, first_id=10))
    assert head.track_ids.tolist() == [10, 12, 15]
    assert np.all(np.isfinite(head.yaw_rad)) and np.all((head.yaw_rad > -np.pi) & (head.yaw_rad <= np.pi))
    assert np.all(head.confidence > 0)
    assert set(module.last_skipped) == {11, 13, 14}
    assert module.last_skipped[11] == "outside the image" and module.last_skipped[13].startswith("too small")
    assert module.cost.calls == 1 and module.cost.crops == 3 and module.cost.per_crop_s > 0
    empty = module.analyze(_frame(), Tracks.empty())
    assert len(empty) == 0 and module.cost.calls == 2 and module.last_skipped == {}


def test_one_batch_gives_the_same_answers_as_one_crop_at_a_time():
    module = make_head_module("biternion", {"backend": "onnx"})
    frame = _frame(3)
    boxes = [[40, 20, 40, 100], [120, 30, 50, 130], [220, 10, 45, 120]]
    together = module.analyze(frame, confirmed_tracks(boxes, first_id=10))
    alone = [module.analyze(frame, confirmed_tracks([b], first_id=10)).yaw_rad[0] for b in boxes]
    assert np.allclose(np.cos(together.yaw_rad - np.array(alone)), 1.0, atol=1e-5)


def test_one_crop_runs_on_one_thread_and_gives_what_the_shared_session_gives():
    module = make_head_module("biternion", {"backend": "onnx"})  # ONNX Runtime's own thread count (one per core)
    threads = module._one_crop_session.get_session_options().intra_op_num_threads
    assert threads == 1 and module._one_crop_session is not module._session
    crops = np.random.default_rng(2).integers(0, 255, (5, *module.input_hw, 3), dtype=np.uint8)
    yaw, kappa = module.predict_crops(crops)  # five crops: the shared session
    alone = [module.predict_crops(crops[k : k + 1]) for k in range(len(crops))]  # one crop: the single-threaded one
    assert np.array_equal(yaw, [y[0] for y, _ in alone]) and np.array_equal(kappa, [k[0] for _, k in alone])
    assert make_head_module("biternion", {"backend": "onnx", "threads": 1})._one_crop_session.get_session_options().intra_op_num_threads == 1


def test_bad_options_and_files_raise_user_errors(tmp_path):
    assert "biternion" in HEAD_MODULES
    with pytest.raises(DettaError, match="unknown head module"):
        make_head_module("nope")
    with pytest.raises(DettaError, match="unknown option"):
        make_head_module("biternion", {"colour": "red"})
    with pytest.raises(DettaError, match="unknown backend"):
        make_head_module("biternion", {"backend": "tpu"})
    with pytest.raises(DettaError, match="no such weights file"):
        make_head_module("biternion", {"weights": str(tmp_path / "none.pt")})
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(DettaError, match="not a torch weights file"):
        make_head_module("biternion", {"weights": str(tmp_path / "junk.pt")})
