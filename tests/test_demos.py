"""The demonstrations command: storage, metadata, resume after an interruption, loader."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch

import rapac_rl.cli.demos as demos
import rapac_rl.cli.kinetix_demos as kinetix_demos
from rapac_rl.data import load_demos, read_metadata

ARGS = ["kinetix/cartpole_thrust", "--chunk", "1", "--samples", "8", "--horizon", "8"]


def record(out, episodes: int) -> None:
    demos.main(ARGS + ["--episodes", str(episodes), "--out", str(out)])


def test_help_is_fast():
    code = "import sys, rapac_rl.cli.demos as d; d.parse_args(['-h'])"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=20)
    assert b"--episodes" in done.stdout


def test_demos_storage_and_loader(tmp_path):
    record(tmp_path, 2)
    data, meta = load_demos(tmp_path)
    steps = sum(meta["episode_steps"].values())
    assert meta["level"] == "cartpole_thrust" and meta["episodes"] == 2
    assert meta["steps"] == steps == data.batch_size[0]
    assert meta["expert"]["config"]["planner"]["samples"] == 8
    assert data["observation"].shape == (steps, 108)
    for key in ("action", "planned_action"):
        assert data[key].shape == (steps, 6) and data[key].dtype == torch.float32
    for key in ("reward", "done", "success"):
        assert data[key].shape == (steps, 1)
    assert data["episode"].tolist() == sorted(data["episode"].tolist())
    ends = data["done"].squeeze(-1)
    assert ends.sum() == 2 and bool(ends[-1])
    assert data["step"][0] == 0 and data["success"].sum() == sum(meta["episode_success"].values())
    # executed actions are the planned ones plus noise, clipped to the thruster range
    assert (data["action"] != data["planned_action"]).any()
    assert data["action"][:, 4:].min() >= 0


def test_resume_after_interruption_continues_without_duplicates(tmp_path, monkeypatch):
    record(tmp_path / "whole", 3)
    original, calls = kinetix_demos.record_episodes, []

    def interrupted(*args, **kwargs):
        if calls:
            raise KeyboardInterrupt
        calls.append(args[3])
        return original(*args, **kwargs)

    monkeypatch.setattr(kinetix_demos, "record_episodes", interrupted)
    with pytest.raises(KeyboardInterrupt):
        record(tmp_path / "resumed", 3)
    assert read_metadata(tmp_path / "resumed")["episodes"] == 1
    monkeypatch.setattr(kinetix_demos, "record_episodes", original)
    record(tmp_path / "resumed", 3)

    whole, _ = load_demos(tmp_path / "whole")
    resumed, meta = load_demos(tmp_path / "resumed")
    assert [c["episodes"] for c in meta["chunks"]] == [[0], [1], [2]]
    assert torch.equal(whole["action"], resumed["action"])  # same per-episode seeds
    assert torch.equal(whole["episode"], resumed["episode"])


def test_resume_refuses_another_seed(tmp_path):
    record(tmp_path, 1)
    with pytest.raises(SystemExit):
        demos.main(ARGS + ["--episodes", "2", "--out", str(tmp_path), "--seed", "1"])


def test_workers_record_the_same_episodes(tmp_path):
    record(tmp_path / "one", 2)
    demos.main(ARGS + ["--episodes", "2", "--out", str(tmp_path / "two"), "--workers", "2"])
    one, _ = load_demos(tmp_path / "one")
    two, meta = load_demos(tmp_path / "two")
    assert meta["episodes"] == 2 and torch.equal(one["action"], two["action"])


def test_expert_episode_replays_into_a_gif_and_a_strip(tmp_path):
    from rapac_rl.envs.kinetix.pictures import replay_frames, write_expert_episode

    record(tmp_path / "demos", 1)
    data, _ = load_demos(tmp_path / "demos")
    frames, reward = replay_frames("cartpole_thrust", data["action"].numpy(), size=48)
    assert len(frames) == data.batch_size[0] + 1
    assert reward == float(data["reward"][-1])  # the replay ends as the recorded episode did
    paths = write_expert_episode(tmp_path / "demos", 0, tmp_path / "pictures", size=48)
    assert [p.suffix for p in paths] == [".gif", ".png"] and all(p.stat().st_size for p in paths)
    with pytest.raises(ValueError, match="episode 5"):
        write_expert_episode(tmp_path / "demos", 5, tmp_path / "pictures")


def test_action_record_rebuilds_the_folder_bit_for_bit(tmp_path):
    from rapac_rl.data.demo_records import load_record

    demos.main(ARGS + ["--episodes", "2", "--out", str(tmp_path / "planned"),
                       "--save-record", str(tmp_path / "rec.npz")])
    actions, _ = load_record(tmp_path / "rec.npz")
    assert sorted(actions) == [0, 1]
    # the replay needs no planner: the record's expert settings are not on the command line
    demos.main(["kinetix/cartpole_thrust", "--out", str(tmp_path / "replayed"),
                "--from-record", str(tmp_path / "rec.npz"), "--workers", "2"])
    planned, meta_planned = load_demos(tmp_path / "planned")
    replayed, meta_replayed = load_demos(tmp_path / "replayed")
    assert set(planned.keys()) == set(replayed.keys())
    for key in planned.keys():
        assert torch.equal(planned[key], replayed[key]), key
    assert {k: v for k, v in meta_planned.items() if k != "chunks"} == \
        {k: v for k, v in meta_replayed.items() if k != "chunks"}


def test_a_larger_recording_noise_is_kept_replayed_and_checked(tmp_path):
    import numpy as np

    from rapac_rl.profiles import KINETIX

    demos.main(ARGS + ["--episodes", "2", "--out", str(tmp_path / "dart"), "--action-noise", "0.5",
                       "--save-record", str(tmp_path / "dart.npz")])
    data, meta = load_demos(tmp_path / "dart")
    assert meta["action_noise"] == 0.5
    planned, applied = data["planned_action"].numpy(), data["action"].numpy()
    low = np.where(np.arange(6) < 4, -1.0, 0.0)  # 4 motors in [-1, 1], 2 thrusters in [0, 1]
    unclipped = (applied > low) & (applied < 1)
    assert 0.4 < (applied - planned)[unclipped].std() < 0.6  # not the evaluation's 0.1
    # the replay takes the record's noise without being told; another one is refused
    demos.main(["kinetix/cartpole_thrust", "--out", str(tmp_path / "replayed"), "--from-record", str(tmp_path / "dart.npz")])
    assert torch.equal(load_demos(tmp_path / "replayed")[0]["observation"], data["observation"])
    with pytest.raises(SystemExit, match="records action noise 0.5, not --action-noise 0.1"):
        demos.main(["kinetix/cartpole_thrust", "--out", str(tmp_path / "x"), "--from-record",
                    str(tmp_path / "dart.npz"), "--action-noise", str(KINETIX.action_noise)])
    with pytest.raises(SystemExit, match="another level, seed, expert, DAgger learner or action noise"):
        record(tmp_path / "dart", 3)


def test_an_open_loop_expert_records_whole_plans_and_replays_bit_for_bit(tmp_path):
    from rapac_rl.data.demo_records import load_record

    demos.main(ARGS + ["--episodes", "2", "--out", str(tmp_path / "open4"), "--replan-every", "4",
                       "--iterations", "3", "--save-record", str(tmp_path / "open4.npz")])
    data, meta = load_demos(tmp_path / "open4")
    assert meta["expert"]["replan_every"] == 4 and meta["expert"]["config"]["planner"]["iterations"] == 3
    # a plan's knots are held 2 steps, and a plan runs 4 steps: the planned actions come in equal pairs
    planned = data["planned_action"][:20]
    assert torch.equal(planned[0::2], planned[1::2])
    record(tmp_path / "free", 1)
    free = load_demos(tmp_path / "free")[0]["planned_action"][:20]
    assert not torch.equal(free[0::2], free[1::2])
    assert "replan_every" not in read_metadata(tmp_path / "free")["expert"]  # older records still compare equal
    # the replay serves the executed actions one by one, whatever K was
    demos.main(["kinetix/cartpole_thrust", "--out", str(tmp_path / "replayed"), "--from-record", str(tmp_path / "open4.npz")])
    replayed = load_demos(tmp_path / "replayed")[0]
    for key in data.keys():
        assert torch.equal(data[key], replayed[key]), key
    assert load_record(tmp_path / "open4.npz")[1]["expert"]["replan_every"] == 4
    with pytest.raises(SystemExit, match="another level, seed, expert, DAgger learner or action noise"):
        demos.main(ARGS + ["--episodes", "3", "--out", str(tmp_path / "open4"), "--iterations", "3"])


def test_a_from_state_expert_labels_a_state_the_same_way_every_time(tmp_path):
    from rapac_rl.data.demo_records import load_record

    demos.main(ARGS + ["--episodes", "2", "--out", str(tmp_path / "fs"), "--from-state",
                       "--save-record", str(tmp_path / "fs.npz")])
    data, meta = load_demos(tmp_path / "fs")
    assert meta["expert"]["config"]["planner"]["from_state"] is True
    # both episodes start from the level's fixed initial state: the same first label, though their samples differ
    starts = torch.nonzero(torch.diff(data["episode"], prepend=torch.tensor([-1]))).flatten()
    assert torch.equal(data["planned_action"][starts[0]], data["planned_action"][starts[1]])
    demos.main(["kinetix/cartpole_thrust", "--out", str(tmp_path / "replayed"), "--from-record", str(tmp_path / "fs.npz")])
    replayed = load_demos(tmp_path / "replayed")[0]
    for key in data.keys():
        assert torch.equal(data[key], replayed[key]), key
    assert load_record(tmp_path / "fs.npz")[1]["expert"]["config"]["planner"]["from_state"] is True
    with pytest.raises(SystemExit, match="another level, seed, expert"):
        demos.main(ARGS + ["--episodes", "3", "--out", str(tmp_path / "fs")])


def test_action_record_refuses_another_level_and_a_diverged_replay(tmp_path):
    import json

    import numpy as np

    demos.main(ARGS + ["--episodes", "1", "--out", str(tmp_path / "planned"),
                       "--save-record", str(tmp_path / "rec.npz")])
    with pytest.raises(SystemExit, match="records cartpole_thrust, not catapult"):
        demos.main(["kinetix/catapult", "--out", str(tmp_path / "x"), "--from-record",
                    str(tmp_path / "rec.npz")])
    with pytest.raises(SystemExit, match="records run seed 0, not --seed 3"):
        demos.main(["kinetix/cartpole_thrust", "--out", str(tmp_path / "x"), "--seed", "3",
                    "--from-record", str(tmp_path / "rec.npz")])
    with np.load(tmp_path / "rec.npz") as f:
        arrays = dict(f)
    meta = json.loads(str(arrays["metadata"]))
    meta["episode_steps"]["0"] += 1
    arrays["metadata"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(SystemExit, match="replayed episode 0 ran"):
        demos.main(["kinetix/cartpole_thrust", "--out", str(tmp_path / "bad"),
                    "--from-record", str(tmp_path / "bad.npz")])
    assert read_metadata(tmp_path / "bad") is None or read_metadata(tmp_path / "bad")["episodes"] == 0


def test_one_command_records_every_family_and_refuses_another_familys_options(tmp_path, capsys):
    from rapac_rl.envs.robomimic.record import main as record_alias

    args = demos.parse_args(["robomimic/can", "--out", str(tmp_path / "can.hdf5")])
    assert (args.workers, args.episodes, args.seed) == (1, None, None)
    replay = demos.parse_args(["robomimic/can", "--out", "x", "--from-record", "r.npz"])
    assert replay.workers == 2  # the RoboMimic profile's replay processes
    assert demos.parse_args(ARGS + ["--out", "x"]).workers == 1
    for argv, message in ((["robomimic/can", "--chunk", "2"], "--chunk applies to kinetix demonstrations"),
                          (["kinetix/catapult", "--keep-failures"], "--keep-failures applies to robomimic"),
                          (["robomimic/can", "--workers", "2"], "the robomimic expert runs in one process"),
                          (["gym/Pendulum-v1"], "expected kinetix/<task> or robomimic/<task>")):
        with pytest.raises(SystemExit) as refused:
            demos.main([*argv, "--out", str(tmp_path / "x")])
        assert refused.value.code == 2 and message in capsys.readouterr().err
    with pytest.raises(SystemExit) as refused:  # the old command forwards to the same checks
        record_alias(["--task", "can", "--out", str(tmp_path / "x"), "--samples", "4"])
    err = capsys.readouterr().err
    assert refused.value.code == 2 and err.startswith("python -m rapac_rl.envs.robomimic.record: error: --samples")
