"""Credentials and ACL generated from a scenario: least privilege, private files, strict
loading (pure; the same configuration on a real router is tests/test_security_zenoh.py)."""

from __future__ import annotations

import json
import stat
from pathlib import Path

import pytest
import zenoh
from zenoh_sessions import client_config, parse, router_config

from synform import wire
from synform.scenario.loading import load_scenario
from synform.scenario.schema import Scenario
from synform.security.acl import ROUTER, access_control, client_processes
from synform.security.credentials import (
    DICTIONARY_FILE,
    MAX_SHARDS,
    SecurityError,
    load_overlay,
    merge_config,
    mesh_zids,
    router_overlay,
    secure_overlays,
    shard_overlay,
    write_secrets,
)


@pytest.fixture
def scn(configs: Path) -> Scenario:
    return load_scenario(configs / "default.toml", ["fleet=lab"])


def allowed(acl: dict, user: str, flow: str, message: str) -> set[str]:
    """Key expressions on which ``user`` may do ``message`` in ``flow``."""
    (policy,) = [p for p in acl["policies"] if p["subjects"] == [user]]
    rules = {r["id"]: r for r in acl["rules"]}
    out: set[str] = set()
    for rid in policy["rules"]:
        r = rules[rid]
        if flow in r["flows"] and message in r["messages"]:
            out |= set(r["key_exprs"])
    return out


def includes(rule_keys: set[str], key: str) -> bool:
    return any(zenoh.KeyExpr(r).includes(zenoh.KeyExpr(key)) for r in rule_keys)


def test_each_agent_puts_only_on_its_own_keys(scn: Scenario) -> None:
    acl, fl = access_control(scn), scn.fleet
    for rid in scn.robots:
        puts = allowed(acl, f"agent/{rid}", "ingress", "put")
        assert puts == {wire.key_tx(fl, rid), wire.key_cmd(fl, rid), wire.key_telemetry(fl, rid)}
        subs = allowed(acl, f"agent/{rid}", "ingress", "declare_subscriber")
        assert subs == {
            f"synform/lab/rx/{rid}/**",
            wire.key_pose(fl, rid),
            wire.key_pose_next(fl, rid),
            wire.key_clock_control(fl, rid),
        }
        received = allowed(acl, f"agent/{rid}", "egress", "put")
        for other in scn.robots:
            assert includes(received, wire.key_rx(fl, rid, other))
            assert includes(received, wire.key_pose(fl, other)) == (other == rid)
            assert includes(received, wire.key_pose_next(fl, other)) == (other == rid)
            if other != rid:
                assert not includes(received, wire.key_rx(fl, other, rid))


def test_only_the_world_publishes_poses_and_nobody_but_the_router_publishes_rx(
    scn: Scenario,
) -> None:
    acl, fl = access_control(scn), scn.fleet
    for user in client_processes(scn):
        puts = allowed(acl, user, "ingress", "put") | allowed(acl, user, "ingress", "reply")
        assert not any(includes(puts, wire.key_rx(fl, r, s)) for s, r in scn.links)
        assert includes(puts, wire.key_pose(fl, "f1")) == (user == "world")
        assert includes(puts, wire.key_pose_next(fl, "f1")) == (user == "world")
        assert (allowed(acl, user, "ingress", "declare_queryable") != set()) == (user == "world")
    assert allowed(acl, "monitor", "ingress", "put") == set()
    # `up` only injects chaos: live clock faults and the record of what it injected.
    assert allowed(acl, "up", "ingress", "put") == {
        "synform/lab/control/clock/*",
        wire.key_chaos(fl),
    }
    assert allowed(acl, "up", "ingress", "liveliness_token") == {"synform/lab/alive/up"}


def test_the_acl_is_default_deny_with_one_subject_per_process(scn: Scenario) -> None:
    acl = access_control(scn, ["1abc"])
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    *users, mesh = acl["subjects"]
    assert [s["usernames"] for s in users] == [[p] for p in (ROUTER, *client_processes(scn))]
    assert mesh == {"id": "emulator-mesh", "zids": ["1abc"]}  # the shards a shard dials
    ids = [r["id"] for r in acl["rules"]]
    assert len(ids) == len(set(ids))
    peer, *rules = acl["rules"]  # only another shard may do everything, both ways
    assert peer["flows"] == ["ingress", "egress"] and peer["key_exprs"] == ["synform/lab/**"]
    assert acl["policies"][0] == {
        "id": ROUTER, "subjects": [ROUTER, "emulator-mesh"], "rules": [peer["id"]]
    }  # fmt: skip
    assert all(r["permission"] == "allow" and len(r["flows"]) == 1 for r in rules)
    every_key = {k for r in acl["rules"] for k in r["key_exprs"]}
    assert all(k.startswith("synform/lab/") for k in every_key)


def test_secrets_are_private_random_and_consistent(scn: Scenario, tmp_path: Path) -> None:
    out = tmp_path / "s"
    files = write_secrets(scn, out)
    assert sorted(files) == sorted([ROUTER, *client_processes(scn)])
    assert stat.S_IMODE(out.stat().st_mode) == 0o700
    for path in [*files.values(), out / DICTIONARY_FILE]:
        assert stat.S_IMODE(path.stat().st_mode) == 0o600, path
    lines = (out / DICTIONARY_FILE).read_text().splitlines()
    users = dict(line.split(":", 1) for line in lines)
    assert list(users) == [ROUTER, *client_processes(scn)]  # the router logs in to peers
    assert len(set(users.values())) == len(users) and all(len(p) >= 43 for p in users.values())
    for process in client_processes(scn):
        usrpwd = load_overlay(out, process)["transport"]["auth"]["usrpwd"]
        assert usrpwd == {"user": process, "password": users[process]}
    again = write_secrets(scn, out)  # regenerating overwrites with fresh passwords, still 0600
    assert (out / DICTIONARY_FILE).read_text() != "\n".join(lines) + "\n"
    assert stat.S_IMODE(again["agent/f1"].stat().st_mode) == 0o600


def test_the_router_overlay_points_at_its_dictionary_wherever_the_folder_is(
    scn: Scenario, tmp_path: Path
) -> None:
    write_secrets(scn, tmp_path / "a")
    (tmp_path / "a").rename(tmp_path / "b")
    router = load_overlay(tmp_path / "b", ROUTER)
    dictionary = Path(router["transport"]["auth"]["usrpwd"]["dictionary_file"])
    assert dictionary == (tmp_path / "b" / DICTIONARY_FILE).resolve()
    password = router["transport"]["auth"]["usrpwd"]["password"]
    assert router["access_control"] == access_control(scn, mesh_zids(password))


def test_zenoh_accepts_every_generated_config_and_rejects_unknown_keys(
    scn: Scenario, tmp_path: Path
) -> None:
    overlays = secure_overlays(scn, tmp_path / "s")
    ep = "tcp/127.0.0.1:7447"
    parse(router_config(ep, overlays[ROUTER]))
    for process in client_processes(scn):
        parse(client_config(ep, overlays[process]))
    typo = router_overlay(scn, "usrpwd.txt", "pw")
    typo["access_control"]["rules"][0]["flow"] = typo["access_control"]["rules"][0].pop("flows")
    with pytest.raises(zenoh.ZError, match="unknown field `flow`"):
        parse(router_config(ep, typo))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda o: o["transport"]["auth"]["usrpwd"].update(usr="x"), "unknown key 'usr'"),
        (lambda o: o["transport"]["auth"]["usrpwd"].update(user="agent/f2"), "expected 'agent/f1'"),
        (lambda o: o["transport"]["auth"]["usrpwd"].pop("password"), "missing key 'password'"),
        (lambda o: o.update(mode="peer"), "unknown key 'mode'"),
    ],
)
def test_a_tampered_client_file_is_refused_naming_the_field(
    scn: Scenario, tmp_path: Path, edit, message: str
) -> None:
    files = write_secrets(scn, tmp_path)
    obj = json.loads(files["agent/f1"].read_text())
    edit(obj)
    files["agent/f1"].write_text(json.dumps(obj))
    with pytest.raises(SecurityError, match=message):
        load_overlay(tmp_path, "agent/f1")


def test_missing_or_unreadable_files_are_one_line_errors(scn: Scenario, tmp_path: Path) -> None:
    with pytest.raises(SecurityError, match="no such file"):
        load_overlay(tmp_path, "world")
    write_secrets(scn, tmp_path)
    (tmp_path / DICTIONARY_FILE).unlink()
    with pytest.raises(SecurityError, match="dictionary_file"):
        load_overlay(tmp_path, ROUTER)
    (tmp_path / "world.json").write_text("{not json")
    with pytest.raises(SecurityError, match="not JSON"):
        load_overlay(tmp_path, "world")


def test_merge_config_keeps_both_sides() -> None:
    base = {"mode": "client", "transport": {"link": {"tx": {"lease": 1000}}}}
    overlay = {"transport": {"auth": {"usrpwd": {"user": "u", "password": "p"}}}}
    merged = merge_config(base, overlay)
    assert merged["transport"]["link"] == {"tx": {"lease": 1000}}
    assert merged["transport"]["auth"]["usrpwd"]["user"] == "u"
    assert base == {"mode": "client", "transport": {"link": {"tx": {"lease": 1000}}}}


def test_each_shard_has_its_own_zenoh_id_from_the_router_password() -> None:
    zids = mesh_zids("pw")
    assert len(set(zids)) == len(zids) == MAX_SHARDS  # one per shard, none shared
    assert all(len(z) == 32 and z[0] != "0" and int(z, 16) > 0 for z in zids)  # Zenoh's form
    assert mesh_zids("another") != zids  # a new folder, new ids
    with pytest.raises(SecurityError, match="at most 64 shards"):
        shard_overlay({"transport": {"auth": {"usrpwd": {"password": "pw"}}}}, MAX_SHARDS + 1)
