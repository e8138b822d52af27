"""The BiternionNet head module: shipped weights, both backends, the batched analyze() contract."""

import numpy as np
import pytest

from detta_studio.analyze import HEAD_MODULES, make_head_module
from detta_studio.analyze.head import SHIPPED_WEIGHTS, BiternionConfig, BiternionHead
from detta_studio.errors import DettaError
from detta_studio.types import Frame, Tracks
from tests.analyze.people import confirmed_tracks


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
    module = make_head_module("biternion", {})  # ONNX Runtime's own thread count (one per core)
    threads = module._one_crop_session.get_session_options().intra_op_num_threads
    assert threads == 1 and module._one_crop_session is not module._session
    crops = np.random.default_rng(2).integers(0, 255, (5, *module.input_hw, 3), dtype=np.uint8)
    yaw, kappa = module.predict_crops(crops)  # five crops: the shared session
    alone = [module.predict_crops(crops[k : k + 1]) for k in range(len(crops))]  # one crop: the single-threaded one
    assert np.array_equal(yaw, [y[0] for y, _ in alone]) and np.array_equal(kappa, [k[0] for _, k in alone])
    assert make_head_module("biternion", {"threads": 1})._one_crop_session.get_session_options().intra_op_num_threads == 1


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
