"""Stop stepping the env copies that have finished the episodes an evaluation asked of them."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.envs.transforms import Transform


class EpisodeBudget(Transform):
    """Lets each env copy run ``episodes`` episodes, then skips it in every later step.

    An evaluation that keeps the first ``episodes`` episodes of every copy (as
    :func:`rapac_rl.rollouts.collect_episodes` does, so that short episodes are not
    favoured) has no use for a copy once that many have finished, but a batched env steps
    all its copies until the slowest is done. This transform counts each copy's finished
    episodes and asks the batched env below it to step only the copies still under budget,
    through torchrl's partial steps (the ``"_step"`` mask that
    :class:`~torchrl.envs.SerialEnv` and :class:`~torchrl.envs.ParallelEnv` honour): a
    skipped copy costs no simulation, and its outputs repeat its last observation with
    ``done`` false and zero reward. Place it outermost, after the executor. An env that
    ignores ``"_step"`` steps every copy as before; one whose copies are all over budget is
    not stepped at all.

    The counts are bookkeeping of one evaluation run, not part of the env's state: they
    live on the transform (torchrl's partial resets hand a transform's ``_reset`` only the
    reset flags), start at zero with a full reset, and survive partial ones.

    Args:
        episodes: episodes each copy runs.

    Examples:
        >>> from torchrl.envs import GymEnv, SerialEnv, TransformedEnv
        >>> env = TransformedEnv(SerialEnv(2, lambda: GymEnv("Pendulum-v1", max_episode_steps=5)),
        ...                      EpisodeBudget(1))
        >>> rollout = env.rollout(12, break_when_any_done=False)
        >>> rollout["next", "done"].sum().item(), env.transform.finished.flatten().tolist()
        (2, [1, 1])
    """

    def __init__(self, episodes: int):
        if episodes < 1:
            raise ValueError(f"EpisodeBudget needs episodes >= 1, got episodes={episodes}")
        super().__init__(in_keys=[], out_keys=[])
        self.episodes = int(episodes)
        self.finished: torch.Tensor | None = None
        """Episodes each copy has finished, ``[*B]`` int64 (None before the first reset)."""

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        partial = tensordict is not None and "_reset" in tensordict.keys()
        if self.finished is None or not partial:
            self.finished = torch.zeros(tensordict_reset.shape, dtype=torch.int64)
        return tensordict_reset

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.finished is not None and (self.finished >= self.episodes).any():
            tensordict.set("_step", (self.finished < self.episodes).to(tensordict.device))
        return tensordict

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        self.finished = self.finished + next_tensordict.get("done").reshape(self.finished.shape).long().cpu()
        return next_tensordict

    def __repr__(self) -> str:
        return f"{type(self).__name__}(episodes={self.episodes})"
