#!/usr/bin/env bash
# The reference for the Kinetix fidelity comparison (docs/kinetix.md, "Fidelity against
# the original"): the original JAX Kinetix (kinetix-env, with its jax2d physics, CPU jax) in
# a virtual environment of its own, so that the project never imports jax. The comparison
# (python -m rapac_rl.cli.kinetix_fidelity) runs its reference side in this venv's python.
# Usage: scripts/kinetix_reference_setup.sh [VENV_DIR]   (default: .venv-kinetix-ref)
# Takes a few minutes (jax and its dependencies from PyPI); rerunning it is a no-op.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="${1:-$root/.venv-kinetix-ref}"
[ -x "$venv/bin/python" ] || python -m venv "$venv"
"$venv/bin/pip" install -q "kinetix-env==3.0.2" "jax2d==1.0.1" "jax[cpu]"
"$venv/bin/python" -c "import kinetix, jax2d, jax; print('kinetix reference ready:', jax.__version__)"
