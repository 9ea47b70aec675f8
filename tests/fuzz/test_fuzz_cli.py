"""Hostile options on every command of the command line (issue 24).

Every option of ``info``, ``run``, ``track``, ``kinematics``, ``allan`` and ``batch`` (read from
the parser, so a new option is fuzzed without a new line here) with the hostile values of
:func:`fuzz_cli.hostile_values`, and every flag added alone, each call in a spawned worker with
a timeout and a fresh working folder: exit status 0, 1 or 2, no traceback, an error line that
names the option or its value, no result left behind by a failure, no exit status 0 for a value
no option accepts (``fuzz_cli.verdict``).
"""

from __future__ import annotations

import fuzz_cli
import pytest
from test_fuzz import Worker, serving

cli_worker = serving(fuzz_cli.serve)


@pytest.mark.parametrize("command", sorted(fuzz_cli.BASE))
def test_baseline_command_runs(command: str, cli_worker: Worker) -> None:
    v = cli_worker.call({"command": command, "option": None, "value": None, "must_fail": False})
    assert not v["problems"] and v["code"] == 0, v


@pytest.mark.parametrize("command", sorted(fuzz_cli.BASE))
def test_hostile_options(command: str, cli_worker: Worker) -> None:
    found = []
    for spec in fuzz_cli.specs():
        if spec["command"] == command:
            v = cli_worker.call(spec)
            found += [f"{v['key']}: {p}" for p in v["problems"]]
    assert not found, f"{len(found)} findings:\n" + "\n".join(found)
