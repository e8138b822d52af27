"""Schedule balance: staggering spreads the analyses evenly over frames."""

import numpy as np
import pytest

from detta_studio.evaluate.speed import schedule_balance


@pytest.mark.parametrize("stride", [2, 3, 4])
def test_staggering_flattens_the_number_of_analyses_per_frame(stride):
    frames = 60
    balance = schedule_balance([np.arange(12)] * frames, strides=(stride,))  # twelve people from the first frame on
    # staggered: all 12 on the first frame (new tracks), then 12 / s on every frame
    counts = np.array([12] + [12 // stride] * (frames - 1), float)
    assert balance["staggered"][str(stride)] == pytest.approx(counts.std() / counts.mean())
    # not staggered: all 12 every s-th frame, none between
    counts = np.array([12 if f % stride == 0 else 0 for f in range(frames)], float)
    assert balance["unstaggered"][str(stride)] == pytest.approx(counts.std() / counts.mean())
