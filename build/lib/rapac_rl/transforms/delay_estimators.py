"""Delay estimators: the executor's guess of a request's delay, made before its response arrives.

A deployment does not know how late a chunk will come back when it requests it, yet the
pending actions it hands the policy must be fixed then. ``DelayedActionChunk(...,
estimator=...)`` draws the true delay ``d`` from its delay model, tells the policy an
estimate ``d_hat`` (the pending actions and ``("pending", "delay")`` are built for ``d_hat``)
and reconciles the two when the response comes (see :class:`DelayedActionChunk`).

An estimator sees the delays measured on the executor's earlier requests (the last
``window`` of them, kept in the tensordict by the executor) and, for simulated estimation
errors, the true delay. Every estimator takes ``bias`` (steps added to every estimate: a
safety margin, or a simulated systematic error) and ``noise`` (the standard deviation, in
steps, of Gaussian noise added before rounding: a simulated random error). Estimates are
rounded to the nearest step and clipped to ``0 .. max_delay``.

Examples:
    >>> import torch
    >>> from torchrl.envs import GymEnv, TransformedEnv
    >>> from rapac_rl.transforms import DelayedActionChunk, QuantileDelay, UniformDelay
    >>> executor = DelayedActionChunk(8, 4, UniformDelay(1, 3), estimator=QuantileDelay(0.9, window=16, initial=3))
    >>> env = TransformedEnv(GymEnv("Pendulum-v1"), executor)
    >>> _ = env.set_seed(0)
    >>> policy = lambda td: td.set("action_chunk", torch.zeros(8, 1))
    >>> rollout = env.rollout(40, policy)
    >>> request = rollout["request"].squeeze(-1)
    >>> rollout["pending", "delay"][request].squeeze(-1).tolist()  # told to the policy
    [0, 3, 2, 2, 3, 3, 3, 3, 3, 3]
    >>> rollout["executor", "delay"][request].squeeze(-1).tolist()  # what each request really took
    [0, 2, 2, 3, 1, 2, 2, 2, 2, 2]
"""

from __future__ import annotations

import abc
import math

import torch


class DelayEstimator(abc.ABC):
    """Guesses each request's delay from the delays measured on earlier requests.

    Args:
        bias: steps added to every estimate.
        noise: standard deviation in steps of Gaussian noise added to every estimate.
        initial: the estimate before any delay has been measured (estimators that use the
            measured delays only).
    """

    window: int = 0
    """How many of the latest measured delays the estimator reads (0: none)."""

    def __init__(self, *, bias: float = 0, noise: float = 0.0, initial: int = 0):
        if not math.isfinite(bias):
            raise ValueError(f"bias must be finite, got bias={bias!r}")
        if not math.isfinite(noise) or noise < 0:
            raise ValueError(f"noise must be a finite std >= 0, got noise={noise!r}")
        if int(initial) != initial or initial < 0:
            raise ValueError(f"initial must be a non-negative integer, got initial={initial!r}")
        self.bias, self.noise, self.initial = float(bias), float(noise), int(initial)

    @abc.abstractmethod
    def guess(self, measured: torch.Tensor, count: torch.Tensor, true_delay: torch.Tensor) -> torch.Tensor:
        """The estimate before bias and noise, float ``[*B, 1]``.

        Args:
            measured: int64 ``[*B, window]``, the latest measured delays, oldest first; only
                the last ``count`` entries of a row are measurements.
            count: int64 ``[*B, 1]``, how many entries of ``measured`` are measurements.
            true_delay: int64 ``[*B, 1]``, the delay the request will really take (only
                simulated estimation errors may read it).
        """

    def estimate(
        self,
        measured: torch.Tensor,
        count: torch.Tensor,
        true_delay: torch.Tensor,
        requests: torch.Tensor,
        max_delay: int,
        generator: torch.Generator,
    ) -> torch.Tensor:
        """The estimate in steps, int64 ``[*B, 1]``; noise is drawn only for the rows of ``requests``."""
        value = self.guess(measured, count, true_delay).to(torch.float64) + self.bias
        if self.noise > 0:
            draws = torch.randn(int(requests.sum()), generator=generator, dtype=torch.float64)
            value = value + self.noise * torch.zeros_like(value).masked_scatter(requests, draws)
        return value.round().clamp(0, max_delay).to(torch.int64)

    def _error_repr(self) -> str:
        parts = [f"bias={self.bias:g}"] if self.bias else []
        return ", ".join(parts + ([f"noise={self.noise:g}"] if self.noise else []))


class OracleDelay(DelayEstimator):
    """Knows each request's true delay: with ``bias`` and ``noise``, a simulated estimation error.

    ``OracleDelay()`` is the executor without an estimator (the paper's setting).

    Examples:
        >>> true = torch.tensor([[1], [3]])
        >>> OracleDelay(bias=1).estimate(torch.zeros(2, 0, dtype=torch.int64), torch.zeros(2, 1, dtype=torch.int64),
        ...                              true, torch.ones(2, 1, dtype=torch.bool), 3, torch.Generator()).tolist()
        [[2], [3]]
    """

    def guess(self, measured, count, true_delay):
        return true_delay.to(torch.float64)

    def __repr__(self) -> str:
        return f"OracleDelay({self._error_repr()})"


class ConstantDelay(DelayEstimator):
    """The same estimate ``k`` for every request: a configured expected delay.

    ``ConstantDelay(0)`` holds no response: every response is installed when it arrives,
    and the policy is told that nothing is pending.

    Examples:
        >>> ConstantDelay(2).estimate(None, None, torch.tensor([[0], [4]]), torch.ones(2, 1, dtype=torch.bool), 4,
        ...                           torch.Generator()).tolist()
        [[2], [2]]
    """

    def __init__(self, k: int, **kwargs):
        super().__init__(**kwargs)
        if int(k) != k or k < 0:
            raise ValueError(f"ConstantDelay needs a non-negative integer, got k={k!r}")
        self.k = int(k)

    def guess(self, measured, count, true_delay):
        return torch.full(true_delay.shape, float(self.k), dtype=torch.float64, device=true_delay.device)

    def __repr__(self) -> str:
        return f"ConstantDelay({', '.join(filter(None, [str(self.k), self._error_repr()]))})"


class LastDelay(DelayEstimator):
    """The delay measured on the previous request (``initial`` before the first measurement).

    Examples:
        >>> measured, count = torch.tensor([[0], [2]]), torch.tensor([[0], [1]])
        >>> LastDelay(initial=1).estimate(measured, count, torch.tensor([[4], [4]]),
        ...                               torch.ones(2, 1, dtype=torch.bool), 4, torch.Generator()).tolist()
        [[1], [2]]
    """

    window = 1

    def guess(self, measured, count, true_delay):
        return torch.where(count > 0, measured[..., -1:], self.initial).to(torch.float64)

    def __repr__(self) -> str:
        return f"LastDelay({', '.join(filter(None, [f'initial={self.initial}', self._error_repr()]))})"


class QuantileDelay(DelayEstimator):
    """The ``q``-quantile of the last ``window`` measured delays (``initial`` before the first).

    The quantile is the smallest measured delay that at least a fraction ``q`` of the
    measurements do not exceed, so ``q = 1`` is the window's maximum: a high ``q`` rarely
    under-estimates, at the price of holding early responses.

    Args:
        q: the quantile, in ``(0, 1]``.
        window: how many of the latest measurements it reads.

    Examples:
        >>> measured = torch.tensor([[0, 0, 1, 3, 2], [1, 1, 1, 1, 4]])
        >>> count = torch.tensor([[3], [5]])  # row 0: only its last 3 entries are measurements
        >>> QuantileDelay(0.5, window=5).estimate(measured, count, torch.zeros(2, 1, dtype=torch.int64),
        ...                                       torch.ones(2, 1, dtype=torch.bool), 4, torch.Generator()).tolist()
        [[2], [1]]
    """

    def __init__(self, q: float = 0.9, window: int = 16, **kwargs):
        super().__init__(**kwargs)
        if not 0 < q <= 1:
            raise ValueError(f"q must lie in (0, 1], got q={q!r}")
        if int(window) != window or window < 1:
            raise ValueError(f"window must be a positive integer, got window={window!r}")
        self.q, self.window = float(q), int(window)

    def guess(self, measured, count, true_delay):
        slots = torch.arange(self.window, device=measured.device)
        valid = slots >= self.window - count
        ordered = torch.where(valid, measured, torch.iinfo(torch.int64).max).sort(-1).values
        # the k-th smallest measurement with k = ceil(q * n): a small tolerance keeps q * n whole
        k = torch.ceil(self.q * count.to(torch.float64) - 1e-9).to(torch.int64).clamp(min=1)
        value = ordered.gather(-1, (k - 1).clamp(max=self.window - 1))
        return torch.where(count > 0, value, self.initial).to(torch.float64)

    def __repr__(self) -> str:
        args = [f"q={self.q:g}", f"window={self.window}", f"initial={self.initial}", self._error_repr()]
        return f"QuantileDelay({', '.join(filter(None, args))})"
