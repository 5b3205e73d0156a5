"""scripts/kinetix_label_spread.py: the split of the expert's first actions into label noise and signal."""

import json
import sys

import numpy as np
import pytest

from project_scripts import load_script

label_spread = load_script("kinetix_label_spread")


def test_spread_splits_replans_of_one_state_from_differences_between_states():
    states = np.array([-1.0, 0.0, 1.0])[:, None, None]  # per-state means: std sqrt(2/3)
    replans = np.array([-0.5, 0.5])[None, :, None]  # within one state: std 0.5
    result = label_spread.spread(states + replans)
    assert result["within_state_std"] == pytest.approx(0.5)
    assert result["between_state_std"] == pytest.approx(np.sqrt(2 / 3))
    assert result["noise_share"] == pytest.approx(0.5 / np.sqrt(0.25 + 2 / 3))


def test_the_script_writes_both_starts_splits_and_refuses_an_unknown_level(tmp_path, monkeypatch):
    out = tmp_path / "spread.json"
    monkeypatch.setattr(sys, "argv", ["kinetix_label_spread.py", "--level", "cartpole_thrust", "--episodes", "1",
                                      "--every", "30", "--replans", "3", "--samples", "8", "--out", str(out)])
    label_spread.main()
    result = json.loads(out.read_text())
    assert result["states"] >= 2 and result["probe"]["samples"] == 8
    for start in ("warm", "cold"):
        assert result[start]["within_state_std"] > 0  # fresh samples move the first action
        assert 0 < result[start]["noise_share"] < 1
    with pytest.raises(SystemExit):
        monkeypatch.setattr(sys, "argv", ["kinetix_label_spread.py", "--level", "nope", "--out", str(out)])
        label_spread.main()
