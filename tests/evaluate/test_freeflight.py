"""Free-flight replay, the Penn Action source, the noise model and the g-h sweep."""

import json

import numpy as np
import pytest

from detta_studio.cli import main
from detta_studio.evaluate.freeflight import (
    JointNoise,
    ObservationSet,
    fit_joint_noise,
    ReplayConfig,
    freeflight_table,
    penn_action_observations,
    replay,
)
from detta_studio.evaluate.sweep import filter_sweep
from detta_studio.filters import FilterConfig, GHGains, ScheduleConfig
from detta_studio.types import JOINT_NAMES

N_JOINTS = len(JOINT_NAMES)


def moving_people(frames=90, tracks=4, speed_px_s=60.0, fps=15.0, noise_px=0.0, seed=0, with_head=True) -> ObservationSet:
    """People sliding sideways at constant speed, head turning at a constant rate; exact or noisy observations."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / fps
    base = rng.uniform(50, 400, (tracks, N_JOINTS, 2))
    truth = base[None] + np.stack([speed_px_s * t, np.zeros_like(t)], axis=1)[:, None, None, :]
    raw = truth + rng.normal(0, noise_px, truth.shape)
    yaw = np.mod(0.8 * t[:, None] + np.linspace(0, 3, tracks)[None] + np.pi, 2 * np.pi) - np.pi
    return ObservationSet(
        timestamps_s=t, alive=np.ones((frames, tracks), bool), description={"source": "test"},
        truth_joints=truth, truth_visible=np.ones((frames, tracks, N_JOINTS), bool), head_size_px=np.full((frames, tracks), 10.0),
        raw_joints=raw, raw_visible=np.ones((frames, tracks, N_JOINTS), bool), raw_confidence=np.ones((frames, tracks, N_JOINTS)),
        truth_yaw=yaw if with_head else None, raw_yaw=yaw.copy() if with_head else None,
        raw_kappa=np.ones((frames, tracks)) if with_head else None)


def test_exact_observations_at_stride_one_are_perfect_and_keep_lags_in_free_flight():
    observations = moving_people()
    raw = replay(observations, ReplayConfig(raw=True))
    assert raw["skeleton"]["pckh"]["mean"] == 100.0 and raw["skeleton"]["offset_px"] == 0.0
    assert raw["head"]["pco"] == 100.0
    keep = replay(observations, ReplayConfig(filter=FilterConfig(kind="keep"), schedule=ScheduleConfig.every(5)))
    predict = replay(observations, ReplayConfig(filter=FilterConfig(gh=GHGains(body_g=0.9, body_h=0.2, wrist_g=0.9, wrist_h=0.2)), schedule=ScheduleConfig.every(5)))
    # keep holds the last observation: 60 px/s · up to 4 frames / 15 fps = up to 16 px behind
    assert keep["skeleton"]["offset_px"] == pytest.approx(60.0 / 15.0 * np.mean([0, 1, 2, 3, 4]), rel=0.05)
    assert predict["skeleton"]["offset_px"] < 0.5 * keep["skeleton"]["offset_px"]  # the motion model follows
    assert predict["skeleton"]["pckh"]["mean"] > keep["skeleton"]["pckh"]["mean"]
    assert keep["analysed_share"]["skeleton"] == pytest.approx(1 / 5, abs=0.02)


def test_the_table_has_every_stride_with_keep_and_predict():
    table = freeflight_table(moving_people(frames=30, noise_px=1.0), strides=(1, 2))
    assert set(table) == {"1", "2"}
    for row in table.values():
        assert {"head_neck", "shoulders", "elbows", "wrists", "pco"} <= set(row["keep"]) and set(row["keep"]) == set(row["predict"])


def test_noise_model_has_the_stated_spread_correlation_outliers_and_dropouts():
    shape = (600, 40, N_JOINTS, 2)
    truth, visible = np.zeros(shape), np.ones(shape[:-1], bool)
    head, alive, dt = np.full(shape[:2], 20.0), np.ones(shape[:2], bool), 1 / 15
    clean = JointNoise(white_sd=0.1, correlated_sd=0.2, correlation_time_s=0.5, outlier_rate=0.0, dropout_rate=0.0)
    observed, present = clean.observe(truth, visible, head, alive, dt)
    assert present.all()
    assert observed.std() == pytest.approx(20.0 * np.hypot(0.1, 0.2), rel=0.05)
    lag1 = np.mean(observed[1:] * observed[:-1]) / np.mean(observed**2)
    assert lag1 == pytest.approx(np.exp(-dt / 0.5) * 0.2**2 / (0.1**2 + 0.2**2), abs=0.03)
    rough = JointNoise(white_sd=0.0, correlated_sd=0.0, outlier_rate=0.2, outlier_duration_s=0.4, outlier_radius_min=1.0,
                       outlier_radius_max=3.0, dropout_rate=0.1)
    observed, present = rough.observe(truth, visible, head, alive, dt)
    length = np.linalg.norm(observed, axis=-1) / 20.0
    outlier = length > 0
    assert outlier.mean() == pytest.approx(0.2, abs=0.02)
    assert length[outlier].min() >= 1.0 - 1e-9 and length[outlier].max() <= 3.0 + 1e-9
    stays = (outlier[1:] & outlier[:-1]).sum() / outlier[:-1].sum()
    assert stays == pytest.approx(1 - dt / 0.4, abs=0.03)  # episodes last 0.4 s on average
    held = outlier[1:] & outlier[:-1]
    assert np.allclose(observed[1:][held], observed[:-1][held])  # an episode keeps its displacement
    assert 1 - present.mean() == pytest.approx(0.1, abs=0.01)


def test_fitting_the_noise_model_recovers_its_parameters():
    frames, tracks = 400, 30
    truth_noise = JointNoise(white_sd=0.08, correlated_sd=0.15, correlation_time_s=0.2, outlier_rate=0.25, outlier_duration_s=0.3,
                             outlier_radius_min=1.0, outlier_radius_max=3.5, dropout_rate=0.1, dropout_rate_invisible=0.4)
    observations = moving_people(frames=frames, tracks=tracks, fps=15.0)
    observations.truth_visible[:, :, 7] = False  # one occluded joint
    observations.raw_joints, observations.raw_visible = truth_noise.observe(
        observations.truth_joints, observations.truth_visible, observations.head_size_px, observations.alive, 1 / 15)
    fitted = fit_joint_noise(observations)
    assert fitted.outlier_rate == pytest.approx(0.25 * 0.97, abs=0.03)  # a few episodes fall within the threshold
    assert fitted.outlier_duration_s == pytest.approx(0.3, rel=0.2)
    assert fitted.outlier_radius_max == pytest.approx(3.5, abs=0.3)
    assert fitted.correlated_sd == pytest.approx(0.15, rel=0.2) and fitted.white_sd == pytest.approx(0.08, rel=0.3)
    assert fitted.correlation_time_s == pytest.approx(0.2, rel=0.3)
    assert fitted.dropout_rate == pytest.approx(0.1, abs=0.01) and fitted.dropout_rate_invisible == pytest.approx(0.4, abs=0.02)


def test_sweep_g1_h0_equals_raw_and_smoothing_helps_noisy_slow_joints():
    observations = moving_people(frames=120, speed_px_s=5.0, noise_px=4.0)
    result = filter_sweep(observations, "wrist", "gh", [0.3, 1.0], [0.0, 0.05])
    assert result["metrics"]["pckh"][1][0] == pytest.approx(result["raw"]["pckh"])  # g = 1, h = 0 is the observation
    assert result["metrics"]["offset_px"][0][1] < 0.8 * result["raw"]["offset_px"]  # smoothing a slow, noisy joint
    head = filter_sweep(moving_people(frames=40), "head", "gh", [1.0], [0.0])
    assert head["metrics"]["pco"][0][0] == head["raw"]["pco"] == 100.0
    kalman = filter_sweep(observations, "wrist", "kalman", [1.0, 1e6], [1.0])
    assert kalman["parameters"] == ["q", "r"] and np.asarray(kalman["metrics"]["offset_px"]).shape == (2, 1)
    assert kalman["metrics"]["offset_px"][0][0] < kalman["metrics"]["offset_px"][1][0]  # low q smooths a slow joint


def test_penn_action_clips_become_tracks_with_neck_and_head_size(shared_data):
    observations = penn_action_observations(shared_data / "penn_action", "test", JointNoise(), limit=6)
    assert observations.tracks == 6 and observations.description["split"] == "test"
    lengths = observations.alive.sum(axis=0)
    assert (lengths >= 1).all() and observations.frames == lengths.max()
    neck, left, right = (JOINT_NAMES.index(n) for n in ("neck", "left_shoulder", "right_shoulder"))
    alive = observations.alive
    np.testing.assert_allclose(observations.truth_joints[alive][:, neck],
                               0.5 * (observations.truth_joints[alive][:, left] + observations.truth_joints[alive][:, right]))
    assert np.isfinite(observations.head_size_px[alive]).all() and (observations.head_size_px[alive] > 5).all()
    assert not observations.raw_visible[~alive].any()


def test_eval_freeflight_penn_writes_the_issue_json_shape(shared_data, tmp_path, capsys):
    out = tmp_path / "ff.json"
    assert main(["eval", "freeflight", "--source", "penn", "--clips", "12", "--json", str(out), "--md", str(tmp_path / "ff.md")]) == 0
    report = json.loads(out.read_text())
    assert report["source"] == "penn" and set(report["strides"]) == {"1", "2", "3", "5"}
    for row in report["strides"].values():
        assert {"keep", "predict", "hz"} <= set(row)
        assert set(row["keep"]) >= {"head_neck", "shoulders", "elbows", "wrists"}
    assert {"raw", "circular-gh", "kalman", "one-euro", "keep"} <= set(report["filtered_vs_raw"])
    assert set(report["adaptive"]) == {"2", "3", "5"}
    assert set(report["joint_frame"]) == {"image", "box"} and set(report["joint_frame"]["box"]) == {"1", "2", "3", "5"}
    assert all(0 < row["analysed_share"]["adaptive"] < 1 for row in report["adaptive"].values())
    assert "Table III" in (tmp_path / "ff.md").read_text()
    assert main(["eval", "freeflight", "--source", "penn", "--strides", "0"]) == 2


def test_sweep_gh_writes_a_png(shared_data, tmp_path):
    png = tmp_path / "gh.png"
    assert main(["sweep", "gh", "--attribute", "elbow", "--clips", "8", "--g", "0.5", "0.9", "--h", "0", "0.2",
                 "--out", str(png), "--json", str(tmp_path / "gh.json")]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    grid = json.loads((tmp_path / "gh.json").read_text())
    assert np.asarray(grid["metrics"]["pckh"]).shape == (2, 2)
    assert main(["sweep", "gh", "--attribute", "head", "--clips", "3", "--out", str(png)]) == 2  # Penn has no head yaw
