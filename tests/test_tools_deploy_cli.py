"""`synform deploy compose|secrets` as a user runs them: files written, secrets never
printed, existing credentials kept unless asked, one-line errors with exit code 2."""

from __future__ import annotations

import stat
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from synform.cli.deploy_cmd import compose_text
from synform.tools import deploy_compose

REPO = Path(__file__).resolve().parents[1]


def synform(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "synform", *args],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=cwd,
    )


def test_secrets_are_written_private_and_never_printed(tmp_path: Path) -> None:
    out = tmp_path / "secrets"
    res = synform("deploy", "secrets", "default", "--out", str(out))
    assert res.returncode == 0, res.stderr
    passwords = [line.split(":", 1)[1] for line in (out / "usrpwd.txt").read_text().splitlines()]
    assert len(passwords) == 9  # the router (for its mesh peers), world, monitor, up, five robots
    assert not any(p in res.stdout + res.stderr for p in passwords)
    assert "agent/f1" in res.stdout
    assert stat.S_IMODE((out / "agent" / "f1.json").stat().st_mode) == 0o600

    again = synform("deploy", "secrets", "default", "--out", str(out))
    assert again.returncode == 2 and "holds credentials already" in again.stderr
    assert "Traceback" not in again.stderr
    assert (out / "usrpwd.txt").read_text().splitlines()[0].endswith(passwords[0])

    forced = synform("deploy", "secrets", "default", "--out", str(out), "--force")
    assert forced.returncode == 0, forced.stderr
    assert (out / "usrpwd.txt").read_text().splitlines()[0].split(":", 1)[1] != passwords[0]


def test_compose_writes_the_file_it_would_print(tmp_path: Path) -> None:
    out = tmp_path / "c" / "compose.yaml"
    res = synform("deploy", "compose", "configs/paper_4_3.toml", "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert out.read_text() == compose_text("configs/paper_4_3.toml", (), out.parent)
    assert '"--fleet", "lab"' in compose_text("paper_4_3", ("fleet=lab",), out.parent)


def test_compose_paths_are_anchored_to_the_files_folder(tmp_path: Path) -> None:
    out = tmp_path / "deep" / "er" / "compose.yaml"
    res = synform("deploy", "compose", "configs/default.toml", "--out", str(out), cwd=REPO)
    assert res.returncode == 0, res.stderr
    doc = yaml.safe_load(out.read_text())
    host = doc["services"]["emulator"]["volumes"][0].split(":")[0]
    assert (out.parent / host).resolve() == (REPO / "configs" / "default.toml").resolve()
    context = doc["services"]["world"]["build"]["context"]
    assert (out.parent / context / "deploy" / "Dockerfile").is_file()


def test_standard_output_is_refused_when_a_path_would_be_relative(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    printed = synform("deploy", "compose", "configs/default.toml", cwd=REPO)
    assert printed.returncode == 2 and printed.stdout == ""
    assert "relative to its own folder" in printed.stderr and "--out FILE" in printed.stderr
    assert len(printed.stderr.strip().splitlines()) == 1, printed.stderr
    # Outside a source tree (no build context) a bundled scenario has no host path at all.
    monkeypatch.setattr(deploy_compose, "REPO", tmp_path)
    text = compose_text("paper_4_3", (), Path.cwd(), folderless=True)
    assert "build" not in yaml.safe_load(text)["services"]["world"]


def test_bad_input_is_one_line_and_exit_code_2(tmp_path: Path) -> None:
    cases = [
        ("deploy", "compose", "no_such_scenario"),
        ("deploy", "secrets", "default", "--set", "robots.f1.leader=ghost", "--out", "x"),
        ("deploy", "compose", "default", "--out", str(tmp_path / "file" / "c.yaml")),
    ]
    (tmp_path / "file").write_text("a file, not a folder")
    for args in cases:
        res = synform(*args, cwd=tmp_path)
        assert res.returncode == 2, (args, res.stderr)
        assert res.stderr.startswith("synform: error:") and "Traceback" not in res.stderr
        assert len(res.stderr.strip().splitlines()) == 1, res.stderr
