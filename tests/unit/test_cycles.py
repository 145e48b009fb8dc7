"""Domain types and cycle statistics (kneetribo.cycles)."""

from __future__ import annotations

import numpy as np

from kneetribo.cycles import mean_sd


def test_mean_sd():
    cycles = np.array([[1.0, 2.0], [3.0, 2.0], [5.0, 2.0]])
    mean, sd = mean_sd(cycles)
    np.testing.assert_allclose(mean, [3.0, 2.0])
    np.testing.assert_allclose(sd, [2.0, 0.0])  # sample SD (ddof=1)
    _, sd_single = mean_sd(cycles[:1])
    assert np.all(np.isnan(sd_single))
