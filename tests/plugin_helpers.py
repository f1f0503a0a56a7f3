"""What the plugin tests share: a plugin module under a fresh name, and the check that a
bad plugin stops `sim` and `up` with one line before anything runs."""

from __future__ import annotations

import subprocess
import textwrap
import uuid
from pathlib import Path

from runtime_procs import synform


def plugin_module(tmp_path: Path, body: str, prefix: str = "plug") -> str:
    """A plugin module under a fresh name (modules stay imported across tests)."""
    name = f"{prefix}_{uuid.uuid4().hex[:10]}"
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(body))
    return name


def assert_refused_before_running(path: Path, field: str, reason: str) -> None:
    """`synform sim` and `synform up` of ``path`` exit 2 with one line naming ``field`` and
    saying ``reason``."""
    for cmd in ("sim", "up"):
        out = subprocess.run(synform(cmd, str(path)), capture_output=True, text=True, timeout=120)
        assert out.returncode == 2, out.stderr
        assert out.stderr.strip().count("\n") == 0
        assert f"{field}:" in out.stderr and reason in out.stderr
