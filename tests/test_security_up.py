"""`synform up` with credentials and the least-privilege ACL, as real processes on loopback:
during a live run a client holding f1's credentials cannot impersonate its leader nor
inject on a link, a wrong password is refused with a one-line reason (at once, not after
the connect timeout), and the formation still settles."""

from __future__ import annotations

import json
import stat
import subprocess
import threading
from pathlib import Path

import pytest
from runtime_procs import Lines, synform
from zenoh_sessions import Session, client_config

from synform import wire
from synform.runtime.transport import free_endpoint
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.security.credentials import load_overlay
from synform.security.forgery_probe import forged_keys_for, probe_forgery

pytestmark = pytest.mark.timeout(120)
LONG_RUN_S = 25  # about how long this module runs: the longest start first (conftest)

SCENARIO = "paper_4_1_line"  # three robots, no delay: this seed settles at 8.5 s in sim
DURATION_S = 16.0
REFUSED_F1 = "refused the session of user 'agent/f1'"


def _secrets(tmp_path: Path) -> Path:
    out = tmp_path / "secrets"
    subprocess.run(synform("deploy", "secrets", SCENARIO, "--out", str(out)), check=True,
                   capture_output=True, timeout=60)  # fmt: skip
    return out


def _refused(procs, endpoint: str, *secrets: str) -> subprocess.CompletedProcess:
    """An agent for f1 started with ``secrets``; it must give up long before its
    (deliberately huge) connect timeout."""
    p = procs.start(synform("agent", "--robot", "f1", "--connect", endpoint,
                            "--connect-timeout", "600", *secrets))  # fmt: skip
    out, err = p.communicate(timeout=60)
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


def test_a_secured_run_refuses_forgeries_and_wrong_passwords_and_settles(
    procs,
    tmp_path: Path,
) -> None:
    secrets_dir = _secrets(tmp_path)
    scn = load_scenario(resolve_scenario(SCENARIO))
    fl = scn.fleet
    endpoint = free_endpoint()
    metrics = tmp_path / "m.json"
    up = procs.start(synform("up", SCENARIO, "--secrets", str(secrets_dir), "--duration",
                             str(DURATION_S), "--listen", endpoint, "--json", str(metrics),
                             "--quiet"))  # fmt: skip
    err = Lines(up.stderr)
    err.wait_for("all processes up", 90)

    # f1's credentials, as a compromised robot would hold them; the monitor's read everything.
    f1 = Session(client_config(endpoint, load_overlay(secrets_dir, "agent/f1")))
    monitor = Session(client_config(endpoint, load_overlay(secrets_dir, "monitor")))
    try:
        relayed: list[str] = []  # the emulator's real relay to f2, which the monitor may see
        link = wire.key_rx(fl, "f2", "leader")
        monitor.subscribe(link, lambda k, p: relayed.append(k))
        forged = forged_keys_for(scn, "f1")
        assert wire.key_tx(fl, "leader") in forged and link in forged
        everything = f"{wire.key_prefix(fl)}/**"
        assert probe_forgery(f1, monitor, everything, wire.key_tx(fl, "f1"), forged) == []
        for _ in range(100):  # the leader sends from its first sampling instant on
            if relayed:
                break
            threading.Event().wait(0.1)
        assert relayed, "the monitor never saw the emulator's relay on rx/f2/leader"
    finally:
        f1.close()
        monitor.close()
    assert up.poll() is None, "the run ended before the probe did: not a live run"

    bad = tmp_path / "bad"
    (bad / "agent").mkdir(parents=True)
    cfg = json.loads((secrets_dir / "agent" / "f1.json").read_text())
    cfg["transport"]["auth"]["usrpwd"]["password"] = "guess"
    (bad / "agent" / "f1.json").write_text(json.dumps(cfg))
    wrong = _refused(procs, endpoint, "--secrets", str(bad))
    assert wrong.returncode == 1 and wrong.stderr.count("\n") == 1, wrong.stderr
    assert f"the router at {endpoint} {REFUSED_F1}: wrong password" in wrong.stderr
    anonymous = _refused(procs, endpoint)
    assert anonymous.returncode == 1, anonymous.stderr
    assert "refused the session: it requires credentials" in anonymous.stderr

    assert up.wait(timeout=DURATION_S + 60) == 0, err.finish()
    m = json.loads(metrics.read_text())
    assert m["shell"] == "up" and m["all_settled"], m["robots"]
    assert procs.leftovers() == []


def test_up_secure_generates_credentials_for_the_run_and_deletes_them(
    procs,
    tmp_path: Path,
) -> None:
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    args = ("--secure", "--duration", "2", "--listen", free_endpoint(), "--quiet")
    up = procs.start(synform("up", SCENARIO, *args), env={**procs.env, "TMPDIR": str(tmp)})
    err = Lines(up.stderr)
    line = err.wait_for("all processes up", 90)
    run_dirs = list(tmp.glob("synform-up-*"))
    assert len(run_dirs) == 1 and stat.S_IMODE(run_dirs[0].stat().st_mode) == 0o700
    folder = run_dirs[0] / "secrets"
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    assert all(stat.S_IMODE(f.stat().st_mode) == 0o600 for f in folder.rglob("*.json"))
    assert up.wait(timeout=60) == 0, err.finish()
    assert not list(tmp.rglob("secrets")), "credentials of the run outlived it"
    assert "all processes up" in line and procs.leftovers() == []


def test_secrets_made_for_another_scenario_stop_everything_before_it_starts(
    procs,
    tmp_path: Path,
) -> None:
    secrets_dir = _secrets(tmp_path)  # for paper_4_1_line: no f3, f4
    emulator = procs.start(synform("emulator", "--scenario", "default", "--listen",
                                   free_endpoint(), "--secrets", str(secrets_dir)))  # fmt: skip
    _, err = emulator.communicate(timeout=60)
    assert emulator.returncode == 2 and "access_control is not the one scenario 'default'" in err
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    up = procs.start(synform("up", "default", "--secrets", str(tmp_path / "none"), "--quiet"),
                     env={**procs.env, "TMPDIR": str(tmp)})  # fmt: skip
    _, err = up.communicate(timeout=60)
    assert up.returncode == 2 and "none/emulator.json: no such file" in err, err
    assert list(tmp.iterdir()) == []  # nothing started, nothing left
