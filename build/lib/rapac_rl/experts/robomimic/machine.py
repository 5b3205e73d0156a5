"""A small stage machine that scripted experts build on.

A subclass defines one method per stage, named ``stage_<name>``, that returns the action
for this step and may call :meth:`StageMachine.goto`; ``ticks`` counts steps in the
current stage. ``done`` is set by the subclass once the demo is complete.

Example:
    >>> import numpy as np
    >>> class Count(StageMachine):
    ...     first = "wait"
    ...     def stage_wait(self):
    ...         if self.ticks >= 2:
    ...             self.done = True
    ...         return np.zeros(1)
    >>> m = Count(None); [m.act() is not None for _ in range(3)], m.done
    ([True, True, True], True)
"""

from __future__ import annotations

import numpy as np


class StageMachine:
    """Base of the scripted experts; ``env`` is the :class:`RobomimicEnv` they act in."""

    first: str = ""

    def __init__(self, env):
        self.env = env
        self.reset()

    def reset(self) -> None:
        """Starts a new episode (call after the env's reset)."""
        self.stage, self.ticks, self.done = self.first, 0, False
        self.visited: list[str] = [self.first]

    def goto(self, stage: str) -> None:
        """Switches to ``stage`` from the next step on."""
        self.stage, self.ticks = stage, -1
        self.visited.append(stage)

    def act(self) -> np.ndarray:
        """The action for the current step."""
        action = getattr(self, f"stage_{self.stage}")()
        self.ticks += 1
        return action
