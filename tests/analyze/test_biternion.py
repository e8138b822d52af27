"""BiternionNet architectures and losses."""

import math

import numpy as np
import pytest
import torch

from detta_studio.analyze.biternion import (
    ARCHITECTURES, MAX_KAPPA, angle_to_biternion, biternion_to_angle, cosine_loss, kappa_nll, von_mises_loss,
)


@pytest.mark.parametrize("name", sorted(ARCHITECTURES))
def test_nets_output_unit_biternions_and_kappa(name):
    torch.manual_seed(0)
    net = ARCHITECTURES[name]().eval()
    output = net(torch.rand(5, 3, *net.input_hw))
    assert output.shape == (5, 3)
    assert torch.allclose(output[:, :2].norm(dim=1), torch.ones(5), atol=1e-5)
    assert torch.all(output[:, 2] > 0) and torch.all(output[:, 2] <= MAX_KAPPA)


def test_gcpr15_has_the_papers_layer_sizes():
    net = ARCHITECTURES["gcpr15"]()
    convs = [m for m in net.features if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [24, 24, 48, 48, 64, 64]
    linears = [m for m in net.head if isinstance(m, torch.nn.Linear)]
    assert [(l.in_features, l.out_features) for l in linears] == [(64 * 5 * 5, 512), (512, 2)]


def test_biternion_round_trip():
    angles = np.array([0.0, 1.0, -2.5, math.pi])
    back = biternion_to_angle(angle_to_biternion(angles).numpy())
    assert np.allclose(np.cos(back - angles), 1.0, atol=1e-9) and np.all(np.abs(back) <= math.pi + 1e-6)


def test_losses_at_known_angles():
    truth = angle_to_biternion([0.0, 0.0])
    same = angle_to_biternion([0.0, 0.0])
    opposite = angle_to_biternion([math.pi, math.pi])
    right = angle_to_biternion([math.pi / 2, math.pi / 2])
    assert float(cosine_loss(same, truth)) == pytest.approx(0.0, abs=1e-6)
    assert float(cosine_loss(opposite, truth)) == pytest.approx(2.0)
    assert float(von_mises_loss(right, truth, kappa=2.0)) == pytest.approx(1 - math.exp(-2.0))
    assert float(von_mises_loss(opposite, truth, kappa=1.0)) == pytest.approx(1 - math.exp(-2.0))


def test_kappa_likelihood_prefers_high_kappa_for_small_errors_only():
    truth = angle_to_biternion([0.0])
    close, far = angle_to_biternion([0.1]), angle_to_biternion([2.0])
    kappas = torch.linspace(0.05, 8.0, 200)
    best_close = kappas[torch.argmin(torch.stack([kappa_nll(k[None], close, truth) for k in kappas]))]
    best_far = kappas[torch.argmin(torch.stack([kappa_nll(k[None], far, truth) for k in kappas]))]
    assert best_close > 5.0 and best_far < 0.2
    predicted = angle_to_biternion([0.3]).requires_grad_(True)
    assert not kappa_nll(torch.tensor([1.0]), predicted, truth).requires_grad  # the angle error is held fixed
