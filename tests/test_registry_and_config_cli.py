"""One registry shape for detectors, trackers, modules and filters; nested config dataclasses as flat flags."""

import argparse

import pytest

from detta_studio.analyze import HEAD_MODULES, SKELETON_MODULES
from detta_studio.config_cli import add_config_arguments, config_from_arguments
from detta_studio.detect import DETECTORS
from detta_studio.errors import DettaError
from detta_studio.filters import FILTERS, FilterConfig, GHGains, KalmanNoise
from detta_studio.registry import Registry
from detta_studio.track import TRACKERS, OnlineTracker


@pytest.mark.parametrize("registry", [DETECTORS, TRACKERS, HEAD_MODULES, SKELETON_MODULES, FILTERS])
def test_every_registry_has_the_one_shape_and_names_the_choices_on_a_bad_name(registry):
    assert isinstance(registry, Registry) and len(registry) >= 1
    with pytest.raises(DettaError, match=f"unknown {registry.kind} 'nope' \\(choose from {', '.join(registry)}\\)"):
        registry.make("nope")


def test_make_builds_from_the_default_config_or_the_given_one():
    assert isinstance(TRACKERS.make("online"), OnlineTracker)
    family = FILTERS.make("kalman", FilterConfig(kind="kalman", kalman=KalmanNoise(head_q=2.0)))
    assert family.head().columns == 1 and family.skeleton().columns == 16
    assert FILTERS.make("gh").head().columns == 2  # the biternion (cos, sin)


def test_nested_filter_parameters_keep_their_flat_flags():
    parser = argparse.ArgumentParser()
    add_config_arguments(parser, FilterConfig)
    args = parser.parse_args(["--filter", "kalman", "--head-g", "0.3", "--joint-kalman-r", "0.5", "--head-one-euro-beta", "2"])
    config = config_from_arguments(FilterConfig, args)
    assert config.kind == "kalman" and config.gh == GHGains(head_g=0.3) and config.kalman.joint_r == 0.5
    assert config.one_euro.head_beta == 2.0 and config.kalman.head_q == KalmanNoise().head_q


def test_filter_config_reads_the_nested_and_the_old_flat_form():
    from dataclasses import asdict

    config = FilterConfig(kind="one-euro", gh=GHGains(wrist_h=0.1), kalman=KalmanNoise(joint_q=5.0))
    assert FilterConfig.from_json(asdict(config)) == config
    flat = {"kind": "one-euro", "wrist_h": 0.1, "joint_kalman_q": 5.0, "something_else": 1}
    assert FilterConfig.from_json(flat) == config
    with pytest.raises(ValueError):
        FilterConfig.from_json({"kind": "median"})
