"""The committed artifacts stay within budget, are all listed in docs/artifacts.md, and every
pathway's base is committed beside it (found by content hash)."""

from pathlib import Path

import torch

from project_scripts import load_script

ROOT = Path(__file__).resolve().parent.parent
artifacts = load_script("artifacts")


def test_committed_artifacts_are_within_budget_and_listed():
    paths = artifacts.artifact_paths()
    assert paths, "no artifacts found under pretrained/ or demo_records/"
    total = sum((ROOT / p).stat().st_size for p in paths)
    assert total <= artifacts.BUDGET_BYTES
    listed = (ROOT / "docs" / "artifacts.md").read_text()
    missing = [p.as_posix() for p in paths if f"`{p.as_posix()}`" not in listed]
    assert not missing, f"regenerate docs/artifacts.md (python scripts/artifacts.py > docs/artifacts.md): {missing}"


def test_every_pathway_names_a_committed_base_by_hash():
    checkpoints = {p: torch.load(ROOT / p, map_location="cpu", weights_only=True)
                   for p in artifacts.artifact_paths() if p.suffix == ".pt"}
    base_hashes = {c["hash"] for c in checkpoints.values() if c["kind"] == "base"}
    pathways = {p: c for p, c in checkpoints.items() if c["kind"] != "base"}
    assert pathways
    orphans = [p.as_posix() for p, c in pathways.items() if c["base"]["hash"] not in base_hashes]
    assert not orphans


def test_over_budget_is_an_error(tmp_path, monkeypatch, capsys):
    (tmp_path / "demo_records").mkdir()
    (tmp_path / "demo_records" / "big.npz").write_bytes(b"\0" * 2000)
    monkeypatch.setattr(artifacts, "ROOT", tmp_path)
    monkeypatch.setattr(artifacts, "BUDGET_BYTES", 1000)
    assert artifacts.main([]) == 1
    assert "over the" in capsys.readouterr().err
