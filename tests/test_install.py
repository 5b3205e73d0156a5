"""``pip install rapac-rl`` installs the core only: its declared dependencies, what importing the
core loads, that the core runs with every optional package missing, and the error that
names the extra to install."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rapac_rl.extras import EXTRAS

ROOT = Path(__file__).resolve().parents[1]
CORE = {"torch", "torchrl", "tensordict", "gymnasium", "numpy", "tqdm"}
#: importable package -> its distribution's name on PyPI, where the two differ
DISTRIBUTIONS = {"PIL": "pillow"}
OPTIONAL = sorted({name for names in EXTRAS.values() for name in names})


def _name(requirement: str) -> str:
    """``"torchrl>=0.14,<0.15"`` -> ``"torchrl"``; ``"rapac-rl[kinetix,plot]"`` -> ``"rapac-rl"``."""
    for stop in "<>=![; ":
        requirement = requirement.split(stop)[0]
    return requirement.strip().lower()


def _project() -> dict:
    tomllib = pytest.importorskip("tomllib")
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def _included_extras(requirements: list[str]) -> set[str]:
    """The extras of this package an extra pulls in (``rapac-rl[kinetix,plot]`` -> kinetix, plot)."""
    own = [r for r in requirements if _name(r) == "rapac-rl"]
    return {e.strip() for r in own for e in r.split("[")[1].split("]")[0].split(",")}


def _run(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          env=os.environ | {"PYTHONPATH": str(ROOT)}).stdout


def test_the_core_dependencies_are_the_core():
    project = _project()
    assert {_name(r) for r in project["dependencies"]} == CORE


def test_every_optional_package_comes_with_its_extra():
    extras = _project()["optional-dependencies"]
    for extra, packages in EXTRAS.items():
        listed = {_name(r) for r in extras[extra]}
        assert {DISTRIBUTIONS.get(p, p).lower() for p in packages} == listed, extra
    assert "mujoco>=3.3,<3.4" in extras["robomimic"]  # robosuite 1.5 fails with later MuJoCo
    assert _included_extras(extras["all"]) == set(EXTRAS)
    assert _included_extras(extras["test"]) == set(EXTRAS) - {"ray"}  # the Ray tests skip without it
    assert {"pytest", "hypothesis", "peft"} <= {_name(r) for r in extras["test"]}


def test_the_readme_and_ci_install_what_the_main_job_and_the_tests_need():
    readme = (ROOT / "README.md").read_text()
    assert 'pip install -e ".[kinetix,plot]" && python -m rapac_rl.eval' in readme
    assert 'pip install -e ".[test]" && python -m pytest -q' in readme
    assert 'pip install -e ".[test]" && python -m pytest -q' in (ROOT / ".ci" / "run").read_text()


def test_importing_the_core_loads_no_optional_package():
    # torchrl itself imports MuJoCo where it is installed: count only what rapac_rl adds
    code = ("import sys\nimport torch, torchrl.envs, tensordict, gymnasium, numpy, tqdm\n"
            f"optional = {OPTIONAL!r}\n"
            "def loaded(): return {n for n in optional if n in sys.modules}\n"
            "before = loaded()\n"
            "import rapac_rl, rapac_rl.transforms, rapac_rl.policies, rapac_rl.envs, rapac_rl.data, rapac_rl.rollouts\n"
            "print(sorted(loaded() - before))")
    assert _run(code).strip() == "[]"


BLOCKED = f"""
import json, sys
for name in {OPTIONAL!r}:
    sys.modules[name] = None  # as if it were not installed: importing it raises ImportError
import torch
from torchrl.envs import TransformedEnv
import rapac_rl, rapac_rl.policies, rapac_rl.rollouts, rapac_rl.baselines, rapac_rl.data.samples
from rapac_rl.envs import list_envs, make_env
from rapac_rl.transforms import DelayedActionChunk

env = TransformedEnv(make_env("gym/Pendulum-v1", seed=0), DelayedActionChunk(4, 2, delay=1))
rollout = env.rollout(6, lambda td: td.set("action_chunk", torch.full((4, 1), 0.5)))
out = {{"envs": len(list_envs()), "executed": rollout["next", "executed_action"].flatten().tolist()}}


def message(call):
    try:
        call()
    except ImportError as error:
        return str(error)


import gymnasium as gym
import rapac_rl.remote
from rapac_rl.data.task_demos import load_task_demos
from rapac_rl.policies import NoiseSchedule
from rapac_rl.results import draw_success_vs_delay

out["errors"] = {{
    "kinetix": message(lambda: make_env("kinetix/cartpole_thrust")),
    "gym.make": message(lambda: gym.make("rapac_rl/Kinetix-cartpole_thrust-v0")),
    "robomimic": message(lambda: make_env("robomimic/can")),
    "hdf5": message(lambda: load_task_demos("demos.hdf5")),
    "diffusers": message(lambda: NoiseSchedule().scheduler("ddim")),
    "plot": message(lambda: draw_success_vs_delay({{}}, "title")),
    "remote": message(lambda: rapac_rl.remote.PolicyClient),
}}
print(json.dumps(out))
"""


def test_the_core_runs_without_any_extra_and_a_missing_extra_says_what_to_install():
    out = json.loads(_run(BLOCKED).splitlines()[-1])
    assert out["envs"] == 19  # the names of every family (RoboMimic with its absolute-action tasks), without building one
    assert out["executed"] == [0.5] * 6
    expected = {"kinetix": ("pymunk", "kinetix"), "gym.make": ("pymunk", "kinetix"),
                "robomimic": ("robosuite", "robomimic"), "hdf5": ("h5py", "robomimic"),
                "diffusers": ("diffusers", "robomimic"), "plot": ("matplotlib", "plot"),
                "remote": ("websockets", "remote")}
    assert out["errors"] == {
        case: f"{package} is not installed; it comes with the optional extra [{extra}]: "
              f"pip install 'rapac-rl[{extra}]'" for case, (package, extra) in expected.items()}


def test_extra_required_passes_other_import_errors_through():
    from rapac_rl.extras import MissingExtra, extra_required

    with pytest.raises(ModuleNotFoundError) as caught, extra_required("kinetix"):
        raise ModuleNotFoundError("No module named 'h5py'", name="h5py")
    assert not isinstance(caught.value, MissingExtra)
    with pytest.raises(ValueError, match="unknown extra 'physics'"), extra_required("physics"):
        pass
