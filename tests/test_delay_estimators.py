"""Delay estimators: their values on known sequences of measured delays."""

from __future__ import annotations

import pytest
import torch

from rapac_rl.transforms import ConstantDelay, DelayedActionChunk, LastDelay, OracleDelay, QuantileDelay


def estimate(estimator, measured, count, true=None, max_delay=4, seed=0):
    measured, count = torch.tensor(measured), torch.tensor(count).view(-1, 1)
    true = torch.zeros_like(count) if true is None else torch.tensor(true).view(-1, 1)
    requests = torch.ones_like(count, dtype=torch.bool)
    out = estimator.estimate(measured, count, true, requests, max_delay, torch.Generator().manual_seed(seed))
    return out.squeeze(-1).tolist()


def test_quantile_of_the_valid_window():
    measured = [[0, 0, 0, 0, 0], [0, 0, 0, 0, 3], [0, 0, 1, 3, 2], [2, 1, 1, 1, 4], [4, 4, 4, 4, 1]]
    count = [0, 1, 3, 5, 1]
    assert estimate(QuantileDelay(0.5, window=5, initial=2), measured, count) == [2, 3, 2, 1, 1]
    assert estimate(QuantileDelay(0.9, window=5, initial=2), measured, count) == [2, 3, 3, 4, 1]
    assert estimate(QuantileDelay(1.0, window=5), measured, count) == [0, 3, 3, 4, 1]
    # 0.6 of 5 measurements is 3 of them: the third smallest of [1, 1, 1, 2, 4]
    assert estimate(QuantileDelay(0.6, window=5), measured[3:4], count[3:4]) == [1]
    assert estimate(QuantileDelay(0.61, window=5), measured[3:4], count[3:4]) == [2]


def test_last_delay_and_margin():
    measured, count = [[0], [3], [1]], [0, 1, 1]
    assert estimate(LastDelay(initial=2), measured, count) == [2, 3, 1]
    assert estimate(LastDelay(initial=2, bias=1), measured, count) == [3, 4, 2]
    assert estimate(LastDelay(initial=2, bias=2), measured, count, max_delay=4) == [4, 4, 3], "clipped to max_delay"
    assert estimate(LastDelay(bias=-2), measured, count) == [0, 1, 0], "clipped to 0"


def test_constant_delay_ignores_measurements():
    assert estimate(ConstantDelay(3), [[1], [4]], [1, 1], [0, 4]) == [3, 3]
    assert estimate(ConstantDelay(3, bias=2), [[1]], [1], [0]) == [4], "clipped to max_delay"


def test_oracle_error_has_the_asked_bias_and_noise():
    true = [2] * 20000
    empty, count = [[] for _ in true], [0] * len(true)
    assert set(estimate(OracleDelay(), empty, count, true)) == {2}
    assert set(estimate(OracleDelay(bias=-1), empty, count, true)) == {1}
    noisy = torch.tensor(estimate(OracleDelay(noise=0.6), empty, count, true, max_delay=8), dtype=torch.float64)
    error = noisy - 2
    assert abs(error.mean()) < 0.02
    # rounding N(0, 0.6): P(|error| >= 1) = P(|N| > 0.5) = 0.405, P(|error| >= 2) = P(|N| > 1.5) = 0.0124
    assert (error.abs() >= 1).double().mean() == pytest.approx(0.405, abs=0.01)
    assert (error.abs() >= 2).double().mean() == pytest.approx(0.0124, abs=0.004)
    again = estimate(OracleDelay(noise=0.6), empty, count, true, max_delay=8)
    assert again == noisy.long().tolist(), "the same generator seed gives the same noise"


def test_noise_is_drawn_for_requesting_rows_only():
    estimator, generator = OracleDelay(noise=1.0), torch.Generator().manual_seed(0)
    true = torch.full((4, 1), 2)
    requests = torch.tensor([[True], [False], [True], [False]])
    out = estimator.estimate(None, None, true, requests, 4, generator)
    draws = torch.randn(2, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    assert out[requests].tolist() == (2 + draws).round().clamp(0, 4).long().tolist()
    assert out[~requests].tolist() == [2, 2]


def test_bad_settings_fail_clearly():
    with pytest.raises(ValueError, match=r"q must lie in \(0, 1\], got q=0"):
        QuantileDelay(0)
    with pytest.raises(ValueError, match="window must be a positive integer, got window=0"):
        QuantileDelay(0.9, window=0)
    with pytest.raises(ValueError, match="noise must be a finite std >= 0, got noise=-1"):
        OracleDelay(noise=-1)
    with pytest.raises(ValueError, match="initial must be a non-negative integer, got initial=1.5"):
        LastDelay(initial=1.5)
    with pytest.raises(ValueError, match="ConstantDelay needs a non-negative integer, got k=-1"):
        ConstantDelay(-1)
    with pytest.raises(TypeError, match="estimator must be a DelayEstimator or None, got estimator=2"):
        DelayedActionChunk(8, 4, 2, estimator=2)


def test_reprs_name_the_settings():
    assert repr(QuantileDelay(0.9, window=8, initial=2, bias=1)) == "QuantileDelay(q=0.9, window=8, initial=2, bias=1)"
    assert repr(OracleDelay(bias=-1, noise=0.5)) == "OracleDelay(bias=-1, noise=0.5)"
    assert repr(LastDelay()) == "LastDelay(initial=0)"
