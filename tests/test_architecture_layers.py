"""The layers of docs/architecture.md hold: import-linter's contracts in pyproject.toml.

grimp reads a package from its folder, and synform.agents, .network_emulator and .sim_world
live in top-level folders (setuptools ``package-dir``), so the check runs on a copy laid
out as an installed package."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from installed_layout import REPO
from installed_layout import installed_layout as _installed_layout


def _lint(root: Path) -> subprocess.CompletedProcess:
    lint = Path(sys.executable).with_name("lint-imports")
    return subprocess.run(
        [str(lint), str(REPO / "pyproject.toml"), "--no-cache"],
        cwd=root,
        env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_every_import_linter_contract_is_kept(tmp_path: Path) -> None:
    root = _installed_layout(tmp_path)
    res = _lint(root)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "0 broken" in res.stdout and "4 kept" in res.stdout, res.stdout


def test_a_core_module_that_reached_into_a_shell_would_be_caught(tmp_path: Path) -> None:
    """The contracts are not vacuous: one forbidden import breaks them."""
    root = _installed_layout(tmp_path)
    clock = root / "synform" / "agents" / "clock.py"
    clock.write_text(clock.read_text() + "\nfrom synform.runtime import transport  # noqa\n")
    res = _lint(root)
    assert res.returncode != 0
    assert "The pure core does no I/O and knows no shell BROKEN" in res.stdout, res.stdout
