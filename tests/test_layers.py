"""Imports point one way: a top-level package of ``controller`` imports only packages in layers below its own.

Read from the source's AST (every ``import``, at module level or inside a function), so an import made
lazily to dodge a cycle counts as much as one at the top. The layers, top to bottom, are the house's
architecture (docs/architecture.md): the commands and the composition of a run on top, then the loop, the
stages it drives, and the small values everything shares at the bottom. Packages in one layer are peers and
do not import each other.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

CONTROLLER = Path(__file__).resolve().parents[1] / "controller"

LAYERS: tuple[tuple[str, ...], ...] = (
    ("__main__",),
    ("cli", "docs_gen"),  # the handpilot command; the generated doc pages
    ("flight",),  # the one loop and the composition of a run (run, fly, demo)
    ("view", "ros"),  # what watches a run: the live view, the RViz view and the simulator as a ROS node
    ("backends", "trajectory"),  # the drones; the drawn path's metric pose and smoothing
    ("gestures", "sim"),  # poses and commands; the simulated world (synthetic hand, Tello physics, mock Tello)
    ("perception",),  # sources, MediaPipe, the feeds, recordings, the camera model
    ("report",),  # flight logs, plots, the post-flight report and picture, the progress line
    ("planning", "hands"),  # the volume, retiming, planner, estimator, tracker; models of the human hand
    ("profile", "jsonfile", "scheduling", "clock", "states", "port_lock", "stop_signals"),
    ("messages", "errors", "shared_data", "choices", "file_kinds"),
)
RANK = {name: rank for rank, layer in enumerate(LAYERS) for name in layer}


def top_level_name(path: Path, root: Path) -> str:
    """``controller/flight/daemon.py`` -> ``flight``; ``controller/messages.py`` -> ``messages``."""
    parts = path.relative_to(root).parts
    return parts[0].removesuffix(".py")


def imported_packages(path: Path, root: Path) -> list[tuple[int, str]]:
    """(line, top-level package) of every import of another ``controller`` package in ``path``."""
    package = f"{root.name}."
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            modules = [node.module]
        elif isinstance(node, ast.Import):
            modules = [alias.name for alias in node.names]
        else:
            continue
        found += [(node.lineno, module.split(".")[1]) for module in modules if module.startswith(package)]
    return found


def back_pointing_imports(root: Path, rank: dict[str, int]) -> list[str]:
    """Every import under ``root`` from a package to one in its own layer or above, as ``file:line a -> b``."""
    wrong = []
    for path in sorted(root.rglob("*.py")):
        source = top_level_name(path, root)
        for line, target in imported_packages(path, root):
            if target != source and rank[target] <= rank[source]:
                wrong.append(f"{path.relative_to(root.parent)}:{line} {source} -> {target}")
    return wrong


def test_that_every_top_level_package_has_its_layer() -> None:
    names = {top_level_name(p, CONTROLLER) for p in CONTROLLER.glob("*") if p.suffix == ".py" or p.is_dir()}
    names -= {"__init__", "__pycache__"}
    assert names == set(RANK), (
        f"place new packages in LAYERS: {sorted(names - set(RANK))}; gone: {sorted(set(RANK) - names)}"
    )


def test_that_no_package_imports_one_in_its_own_layer_or_above() -> None:
    assert back_pointing_imports(CONTROLLER, RANK) == []


@pytest.mark.parametrize(
    ("source", "statement", "caught"),
    [
        ("view/model.py", "from controller.flight.daemon import TickObserver\n", True),
        ("report/run_report.py", "def f() -> None:\n    import controller.flight.daemon\n", True),  # lazily too
        ("view/model.py", "from controller.ros import viz\n", True),  # a peer
        ("flight/run.py", "from controller.view.launch import open_view\n", False),  # downwards
    ],
)
def test_that_the_check_catches_a_back_pointing_import(
    tmp_path: Path, source: str, statement: str, caught: bool
) -> None:
    root = tmp_path / "controller"
    file = root / source
    file.parent.mkdir(parents=True)
    file.write_text(statement, encoding="utf-8")
    assert bool(back_pointing_imports(root, RANK)) is caught
