"""Without the `monitor` and `report` extras (the slim container image), every process
of a run still starts, and a command that needs Rerun or matplotlib says which extra to
install in one line."""

from __future__ import annotations

import subprocess
import sys

import pytest

# Runs the CLI as if Rerun and matplotlib were not installed (None in sys.modules makes
# their import raise ModuleNotFoundError, as in an image without them).
WITHOUT_EXTRAS = """
import sys
for m in ("rerun", "rerun_cli", "matplotlib"):
    sys.modules[m] = None
from synform.cli.main import main
sys.argv = ["synform", *sys.argv[1:]]
main()
"""


def synform(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", WITHOUT_EXTRAS, *args], capture_output=True, text=True, timeout=60
    )


@pytest.mark.parametrize("command", ["agent", "world", "emulator", "up", "build-solver", "deploy"])
def test_the_runtime_commands_load_without_the_extras(command: str) -> None:
    res = synform(command, "--help")
    assert res.returncode == 0 and "Usage: synform" in res.stdout, res.stderr


def test_the_help_lists_a_command_whose_extra_is_missing() -> None:
    res = synform("--help")
    assert res.returncode == 0, res.stderr
    assert "monitor       (not installed: pip install 'synform[monitor]')" in res.stdout


@pytest.mark.parametrize(
    ("args", "extra"),
    [(("monitor", "--fleet", "x"), "monitor"), (("report", "."), "report")],
)
def test_a_command_needing_an_extra_fails_in_one_line(args: tuple[str, ...], extra: str) -> None:
    res = synform(*args)
    assert res.returncode == 1 and "Traceback" not in res.stderr, res.stderr
    assert res.stderr.strip().splitlines() == [
        f"synform: error: {'rerun' if extra == 'monitor' else 'matplotlib'} is not installed: "
        f"pip install 'synform[{extra}]'"
    ]
