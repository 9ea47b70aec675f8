"""The package's structure: no import cycles, one registry of filter names, every module's examples."""

from __future__ import annotations

import ast
import doctest
import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import imuflow
import imuflow.cli
from imuflow import evaluate as ev
from imuflow.filters import FILTERS

PACKAGE = Path(imuflow.__file__).parent


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def import_graph() -> dict[str, set[str]]:
    """Module → the imuflow modules it imports anywhere (top level or inside functions)."""
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for mod, path in modules.items():
        package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")
                    base = ".".join([*parts[: len(parts) - node.level + 1], base])
                targets = [base] + [f"{base}.{a.name}" for a in node.names]
            for t in targets:
                t = t.strip(".")
                while t and t not in modules:
                    t = t.rpartition(".")[0]
                if t and t != mod:
                    graph[mod].add(t)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def ancestors_excluded(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The graph without a package's edges to its own submodules (``__init__`` re-exports them)."""
    return {m: {t for t in ts if not t.startswith(m + ".")} for m, ts in graph.items()}


def test_no_import_cycle_between_evaluate_report_cli_and_datasets() -> None:
    graph = ancestors_excluded(import_graph())
    assert "imuflow.evaluate.runner" in graph and "imuflow.datasets.broad" in graph
    mine = ("imuflow.evaluate", "imuflow.report", "imuflow.cli", "imuflow.datasets", "imuflow.metrics")
    found = [c for c in cycles(graph) if any(m.startswith(mine) for m in c)]
    assert found == []
    # the direction of the layers: evaluate never reaches report or the command line
    reach = set()
    todo = ["imuflow.evaluate.runner", "imuflow.evaluate.search", "imuflow.evaluate.results"]
    while todo:
        m = todo.pop()
        for t in graph[m]:
            if t not in reach:
                reach.add(t)
                todo.append(t)
    assert not reach & {"imuflow.report", "imuflow.cli"}


@pytest.mark.parametrize(
    "order",
    [
        ["imuflow.report", "imuflow.evaluate"],
        ["imuflow.evaluate", "imuflow.report"],
        ["imuflow.evaluate.results", "imuflow.report"],
        ["imuflow.cli", "imuflow.evaluate"],
        ["imuflow.datasets", "imuflow.evaluate.search"],
    ],
)
def test_modules_import_in_either_order_in_a_fresh_interpreter(order: list[str]) -> None:
    code = "; ".join(f"import {m}" for m in order)
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)


SUBMODULES = [
    *sorted(
        m.name
        for pkg in (imuflow.evaluate, imuflow.datasets, imuflow.cli)
        for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + ".")
    ),
    "imuflow.cli",
]


@pytest.mark.parametrize("name", SUBMODULES)
def test_docstring_examples_of_subpackage_modules(name: str) -> None:
    module = importlib.import_module(name)
    flags = doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS
    result = doctest.testmod(module, optionflags=flags, extraglobs={"np": np})
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"


# ------------------------------------------------------------------------------------------
# one registry of filter names
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(FILTERS))
def test_every_registered_filter_resolves_by_name_9d_and_6d(name: str) -> None:
    spec = ev.resolve(name)[0]
    assert spec.factory is FILTERS[name] and spec.name == name and spec.mag is None
    six = ev.resolve(f"{name}:6d")[0]
    assert six.factory is FILTERS[name] and six.mag is False and six.name == f"{name}:6d"
    assert name in ev.available_filters()


def test_every_registered_filter_is_evaluated_by_name() -> None:
    from imuflow import simulate

    rec = simulate.simulate(simulate.random_motion(8.0, 100.0, seed=3), seed=3, name="sim")
    names = [*FILTERS, *(f"{n}:6d" for n in FILTERS)]
    res = ev.evaluate(names, [rec], workers=1)
    assert res.filters == names
    for n in names:
        total = res.values(n, "total")
        assert total.shape == (1, 1) and np.isfinite(total).all(), n
    # fusing the accelerometer bounds the tilt: every filter but plain integration beats 10°
    for n in names:
        if not n.startswith("gyro"):
            assert res.values(n, "inclination")[0, 0] < 10.0, n


def test_cli_accepts_exactly_the_registered_and_peer_names() -> None:
    import argparse

    from imuflow.cli._common import filter_name as _filter_name

    for n in [*FILTERS, *ev.PEERS]:
        assert _filter_name(n) == n and _filter_name(f"{n}:6d") == f"{n}:6d"
    with pytest.raises(argparse.ArgumentTypeError, match="unknown filter"):
        _filter_name("cf")
    with pytest.raises(argparse.ArgumentTypeError, match="suffix"):
        _filter_name("complementary:7d")


def test_unknown_names_and_missing_peers_are_imuflow_errors() -> None:
    from imuflow.errors import ImuflowError

    with pytest.raises(ev.UnknownNameError, match=r"Unknown filter 'nope'.*euler.*offline") as e:
        ev.resolve("nope")
    assert isinstance(e.value, ImuflowError) and isinstance(e.value, KeyError)
    assert "'" not in str(e.value)[:1]  # a sentence, not KeyError's quoted repr
    with pytest.raises(ev.EvaluationError, match="suffix"):
        ev.resolve("complementary:3d")
    with pytest.raises(ev.SpecError, match="path"):
        ev.evaluate("complementary", "/some/folder")
    with pytest.raises(ev.SpecError, match="Expected a filter"):
        ev.resolve(42)
    with pytest.raises(TypeError, match="yield Recording"):  # SpecError is also a TypeError
        ev.evaluate("complementary", [1, 2])


def test_missing_peer_package_is_reported_as_missing_dependency(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: None if n == "vqf" else real(n, *a))
    assert "vqf" not in ev.available_filters()
    with pytest.raises(ev.MissingDependencyError, match="pip install vqf") as e:
        ev.resolve("vqf:6d")
    assert isinstance(e.value, ImportError)
