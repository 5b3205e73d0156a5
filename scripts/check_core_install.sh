#!/usr/bin/env bash
# The core install in a clean virtual environment: `pip install rapac-rl` without extras
# imports, runs the executor on gym/Pendulum-v1, and names the extra a benchmark needs.
# Not part of the test suite (it installs torch: about 1 min of CPU, longer on a busy disk).
# Usage: scripts/check_core_install.sh [VENV_DIR]   (default: a fresh temporary folder)
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d)"
venv="${1:-$work/core-venv}"
git -C "$root" archive --prefix=src/ HEAD | tar -x -C "$work"  # the committed tree; the build stays out of the checkout
python -m venv "$venv"
"$venv/bin/pip" install -q torch==2.13.0
"$venv/bin/pip" install -q "$work/src"
cd "$work"  # away from the checkout: import the installed package
"$venv/bin/python" - <<'PY'
import sys

import torch
from torchrl.envs import TransformedEnv

import rapac_rl.baselines, rapac_rl.policies, rapac_rl.rollouts  # noqa: F401
from rapac_rl.envs import make_env
from rapac_rl.extras import EXTRAS, MissingExtra
from rapac_rl.transforms import DelayedActionChunk

env = TransformedEnv(make_env("gym/Pendulum-v1", seed=0), DelayedActionChunk(8, 4, delay=2))
assert env.rollout(8, lambda td: td.set("action_chunk", torch.zeros(8, 1)))["request"].sum() == 2
try:
    make_env("kinetix/cartpole_thrust")
except MissingExtra as error:
    assert "pip install 'rapac-rl[kinetix]'" in str(error), error
else:
    raise SystemExit("kinetix built without the [kinetix] extra: is pymunk installed by the core?")
loaded = sorted(n for names in EXTRAS.values() for n in names if n in sys.modules)
assert not loaded, f"the core loaded optional packages: {loaded}"
print("core install: ok")
PY
