"""The methods ``python -m rapac_rl.eval`` compares and the trainings ``python -m rapac_rl.train`` runs.

Every method is one :class:`Method` in one file of this package, registered with
:func:`register` when the file is imported; :data:`BUILTIN` lists the files imported here,
in the paper's order (Naive, RTC, A2C2, RAPAC-DP, then the variants of Table I; then the
scripted Pendulum methods). docs/adding_a_method.md shows how a new one is added.

- ``gym/Pendulum-v1``: a scripted model-based planner (no learning).
- ``kinetix/<level>`` and ``robomimic/<task>``: learned policies, loaded from
  ``CHECKPOINTS/<task>/seed<s>/<folder>/final.pt`` as ``python -m rapac_rl.train`` writes them
  (flow policies on Kinetix, diffusion transformers with a two-frame observation history on
  RoboMimic), where the folder is the method's name, or ``base`` for the methods that reuse
  the base.

Examples:
    >>> from rapac_rl.methods import default_methods, methods_for
    >>> list(methods_for("kinetix/cartpole_thrust"))  # doctest: +NORMALIZE_WHITESPACE
    ['naive', 'rtc', 'rtc-hard', 'a2c2', 'rapac', 'rapac-lora', 'rapac-target', 'rapac-delay', 'rapac-bypass',
     'rapac-bypass-d0']
    >>> default_methods("gym/Pendulum-v1")
    ['naive', 'pending-aware', 'response-blind']
"""

import importlib

from rapac_rl.methods.registry import (
    BuiltMethod, Job, Method, MethodContext, Training, ablation_rows, all_methods, checkpoint_path, default_methods,
    load_actor, load_checkpoint, methods_for, register, register_training, trainings, unregister,
)

BUILTIN = ("base", "naive", "rtc", "a2c2", "rapac", "pendulum")
"""The method files of this package, imported (so registered) in this order."""

for _module in BUILTIN:
    importlib.import_module(f"rapac_rl.methods.{_module}")

__all__ = [
    "BUILTIN", "BuiltMethod", "Job", "Method", "MethodContext", "Training", "ablation_rows", "all_methods",
    "checkpoint_path", "default_methods", "load_actor", "load_checkpoint", "methods_for", "register",
    "register_training", "trainings", "unregister",
]
