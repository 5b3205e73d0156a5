"""The library's folders import only downward (the layers of ``rapac_rl/__init__.py``).

Every ``import`` of every module is read from its source (``ast``, function-level imports
included), so a lazy import breaks the rule as much as a top-level one.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import rapac_rl

PACKAGE = Path(rapac_rl.__file__).parent

#: The library, lowest first; a module may import its own unit and the units of lower layers.
#: A unit is a top-level module or folder of ``rapac_rl``; those not listed here (the commands:
#: eval, train, demos, ...) form the top layer and may import anything.
LAYERS: list[set[str]] = [
    {"atomic_files", "progress", "arguments", "extras", "profiles"},
    {"results"},
    {"transforms"},
    {"policies"},
    {"data"},
    {"baselines"},
    {"rollouts"},
    {"envs"},
    {"experts"},
    {"remote"},
]

#: Folders of the top layer: the commands and the method registry (whose methods name their training jobs).
TOP_FOLDERS = {"cli", "methods"}

#: Old ``python -m`` paths kept as thin aliases of a command in ``rapac_rl.cli`` (scripts call
#: them): they belong to the top layer wherever they sit, and run a command of ``rapac_rl.cli``.
COMMAND_ALIASES: set[str] = {"rapac_rl.envs.robomimic.record"}


def _layer(unit: str) -> int:
    return next((i for i, units in enumerate(LAYERS) if unit in units), len(LAYERS))


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> list[tuple[str, int]]:
    """Every ``rapac_rl`` module ``path`` imports (relative imports resolved), with its line."""
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                name = f"{base}.{node.module}" if node.module else base
            else:
                name = node.module
            found.append((name, node.lineno))
    return [(name, line) for name, line in found if name == "rapac_rl" or name.startswith("rapac_rl.")]


def _unit(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def upward_imports() -> list[tuple[str, str, int]]:
    """(importing module, imported module, line) of every import from a higher layer."""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = _module_name(path)
        unit = _unit(module)
        if unit is None or module in COMMAND_ALIASES:
            continue
        for name, line in _imports(path):
            target = _unit(name)
            if target is not None and target != unit and _layer(target) > _layer(unit):
                found.append((module, name, line))
    return found


def test_the_library_imports_only_downward():
    bad = [f"{module} (line {line}) imports {name}" for module, name, line in upward_imports()]
    assert not bad, "imports from a higher layer (see LAYERS):\n" + "\n".join(bad)


def test_command_aliases_run_a_command():
    for module in COMMAND_ALIASES:
        path = PACKAGE.parent / (module.replace(".", "/") + ".py")
        assert "cli" in {_unit(name) for name, _ in _imports(path)}, module


def test_every_library_folder_has_a_layer():
    folders = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    assert folders <= set().union(*LAYERS) | TOP_FOLDERS, folders - set().union(*LAYERS) - TOP_FOLDERS


@pytest.mark.parametrize("source, expected", [
    ("from rapac_rl.data import load_demos", ["rapac_rl.data"]),
    ("from ...data.demos import load_demos", ["rapac_rl.data.demos"]),
    ("from .. import make_env", ["rapac_rl.envs"]),
    ("from . import LEVELS", ["rapac_rl.envs.kinetix"]),
    ("def f():\n    import rapac_rl.experts.mppi", ["rapac_rl.experts.mppi"]),
    ("import numpy", []),
])
def test_imports_are_read_with_relative_and_lazy_ones(tmp_path, monkeypatch, source, expected):
    folder = tmp_path / "rapac_rl" / "envs" / "kinetix"
    folder.mkdir(parents=True)
    path = folder / "probe.py"
    path.write_text(source)
    monkeypatch.setattr(f"{__name__}.PACKAGE", tmp_path / "rapac_rl")
    assert [name for name, _ in _imports(path)] == expected
