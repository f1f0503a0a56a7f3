"""``synform up`` without ``--listen`` takes a free loopback port and prints it, so two runs
on one machine never clash; with ``--listen`` it keeps the given endpoint."""

from __future__ import annotations

import socket

import pytest
from click.testing import CliRunner

from synform.cli import up_cmd
from synform.cli.main import cli


def _run(monkeypatch: pytest.MonkeyPatch, *args: str) -> tuple[str, str]:
    seen = {}

    def fake_run(run, console, err_console) -> int:
        seen["endpoint"] = run.endpoint
        return 0

    monkeypatch.setattr(up_cmd, "run_fleet", fake_run)
    res = CliRunner().invoke(cli, ["up", "default", "--quiet", *args])
    assert res.exit_code == 0, res.output
    return seen["endpoint"], res.output


def test_up_picks_a_free_port_and_prints_it(monkeypatch: pytest.MonkeyPatch) -> None:
    first, out = _run(monkeypatch)
    assert first.startswith("tcp/127.0.0.1:") and f"router endpoint: {first}" in out
    port = int(first.rsplit(":", 1)[1])
    with socket.socket() as s:  # free right after it was chosen
        s.bind(("127.0.0.1", port))


def test_up_keeps_an_explicit_endpoint(monkeypatch: pytest.MonkeyPatch) -> None:
    ep, out = _run(monkeypatch, "--listen", "tcp/127.0.0.1:17999")
    assert ep == "tcp/127.0.0.1:17999" and "router endpoint" not in out
