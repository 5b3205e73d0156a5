"""DAgger episodes: the learner's chunks run, the expert's labels are stored, the record replays, and trains beside demos."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch
from tensordict import TensorDict

import rapac_rl.cli.demos as demos
from rapac_rl.data import load_demos, read_metadata
from rapac_rl.data.demos import write_metadata
from rapac_rl.data.task_demos import load_task_demos
from rapac_rl.policies.checkpoint import file_hash

TASK = "kinetix/cartpole_thrust"
EXPERT = ["--samples", "8", "--horizon", "8"]
ARGS = [TASK, "--chunk", "1", *EXPERT]


@pytest.fixture(scope="module")
def learner(untrained_cartpole_base):
    return untrained_cartpole_base


@pytest.fixture(scope="module")
def dagger(learner, tmp_path_factory):
    out = tmp_path_factory.mktemp("dagger")
    demos.main(ARGS + ["--dagger", str(learner), "--seed", "1", "--episodes", "2", "--out", str(out / "folder"),
                       "--save-record", str(out / "dagger.npz")])
    return out


def test_the_learner_acts_and_the_expert_labels_every_state(learner, dagger):
    from rapac_rl.cli.kinetix_demos import base_actor
    from rapac_rl.envs.kinetix import make_kinetix_env
    from rapac_rl.experts import MPPIExpert, expert_config
    from rapac_rl.experts.episodes import episode_seed
    from rapac_rl.profiles import KINETIX

    data, meta = load_demos(dagger / "folder")
    assert meta["learner"] == {"checkpoint": str(learner), "sha256": file_hash(learner)}
    first = data[data["episode"] == 0]
    seed = episode_seed(1, 0)
    # the env was given the learner's first chunk, sampled from the episode's seed ...
    env = make_kinetix_env("cartpole_thrust", num_envs=1, action_noise=KINETIX.action_noise)
    env.set_seed(seed)
    obs = env.reset()["observation"]
    actor = base_actor(str(learner), "cartpole_thrust", KINETIX.noise_scale)
    actor.generator.manual_seed(seed)
    chunk = actor(TensorDict(observation=obs, batch_size=[1]))["action_chunk"][0]
    assert torch.allclose(first["given_action"][:KINETIX.execute], chunk[:KINETIX.execute])
    # ... and the label of the first state is the expert's first planned action from it
    expert = MPPIExpert(env, expert_config("cartpole_thrust", samples=8, horizon=8))
    expert.rng = np.random.default_rng(seed)
    expert.reset()
    assert np.allclose(first["planned_action"][0].numpy(), expert.plan(0)[0])
    assert not torch.equal(first["planned_action"], first["given_action"])


def test_a_dagger_record_replays_bit_for_bit_without_learner_or_expert(dagger):
    demos.main([TASK, "--out", str(dagger / "replayed"), "--from-record", str(dagger / "dagger.npz")])
    recorded, meta = load_demos(dagger / "folder")
    replayed, meta_replayed = load_demos(dagger / "replayed")
    assert set(recorded.keys()) == set(replayed.keys()) and "given_action" in replayed.keys()
    for key in recorded.keys():
        assert torch.equal(recorded[key], replayed[key]), key
    assert meta_replayed["learner"] == meta["learner"]


def test_dagger_episodes_train_beside_the_demonstrations(dagger, tmp_path):
    demos.main(ARGS + ["--episodes", "1", "--out", str(tmp_path / "demos")])
    steps, task = load_task_demos(f"{tmp_path / 'demos'},{dagger / 'folder'}")
    own, _ = load_demos(tmp_path / "demos")
    extra, _ = load_demos(dagger / "folder")
    assert task == TASK and "given_action" not in steps.keys()
    assert steps.shape[0] == own.shape[0] + extra.shape[0]
    assert torch.equal(steps["planned_action"][own.shape[0]:], extra["planned_action"])
    assert torch.unique_consecutive(steps["episode"]).tolist() == [0, 1, 2]


def test_bad_dagger_input_is_refused_by_name(learner, dagger, tmp_path):
    with pytest.raises(SystemExit, match="--dagger .*missing.pt"):
        demos.main(ARGS + ["--dagger", str(tmp_path / "missing.pt"), "--out", str(tmp_path / "a")])
    with pytest.raises(SystemExit, match="does not combine with --replan-every 4"):
        demos.main(ARGS + ["--dagger", str(learner), "--replan-every", "4", "--out", str(tmp_path / "b")])
    # more episodes than the record holds need the record's learner
    with pytest.raises(SystemExit, match="needs --dagger with the record's learner"):
        demos.main(ARGS + ["--episodes", "3", "--out", str(tmp_path / "c"), "--from-record", str(dagger / "dagger.npz")])
    # a folder of the expert's own episodes is not extended with DAgger ones
    demos.main(ARGS + ["--episodes", "1", "--out", str(tmp_path / "own")])
    with pytest.raises(SystemExit, match="another level, seed, expert, DAgger learner"):
        demos.main(ARGS + ["--dagger", str(learner), "--episodes", "2", "--out", str(tmp_path / "own")])
    assert read_metadata(tmp_path / "own")["episodes"] == 1  # nothing already written is lost


def test_joined_demonstrations_must_hold_one_task(dagger, tmp_path):
    other = tmp_path / "other"
    shutil.copytree(dagger / "folder", other)
    write_metadata(other, {**read_metadata(other), "env": "kinetix/catapult"})
    with pytest.raises(ValueError, match="several tasks"):
        load_task_demos(f"{dagger / 'folder'},{other}")
