"""Run-time fault commands: parsed into typed changes, applied to links atomically, a bad
command refused with a reason and no effect; stats as plain, serializable dicts."""

from __future__ import annotations

import json

import pytest
from link_helpers import links, scenario, send

from synform.assembly.fault_control import FaultControl
from synform.assembly.links import build_links
from synform.scenario.fault_commands import (
    ClearFaults,
    FaultCommandError,
    SetFaults,
    ShowFaults,
    compact_changes,
    parse_fault_command,
)
from synform.scenario.network import GilbertElliottLossCfg, UniformDelayCfg

NET = {"dmax_s": 1.0, "delay": {"dist": "uniform_steps", "min_steps": 0, "max_steps": 10}}


def control(network: dict | None = None) -> FaultControl:
    scn = scenario(network or NET, followers=("f1", "f2", "f3"))
    return FaultControl(build_links(scn, seed=2), scn)


def test_parse_set_into_typed_changes():
    cmd = parse_fault_command("set 'leader->f1' loss=0.3 delay=uniform:0:0.5 fifo=on")
    assert isinstance(cmd, SetFaults) and cmd.pattern == "leader->f1"
    assert cmd.changes["loss"].model == "bernoulli" and cmd.changes["loss"].p == 0.3
    assert cmd.changes["delay"] == UniformDelayCfg(dist="uniform", min_s=0.0, max_s=0.5)
    assert cmd.changes["fifo"] is True
    ge = parse_fault_command("set * loss=gilbert_elliott:0.05:0.25:0.9:0.01").changes["loss"]
    assert ge == GilbertElliottLossCfg(
        model="gilbert_elliott", p=0.05, r=0.25, loss_bad=0.9, loss_good=0.01
    )
    toml = parse_fault_command("""set *->f2 'delay={dist="normal",mean_s=0.4,std_s=0.1,max_s=1}'""")
    assert toml.changes["delay"].dist == "normal" and toml.changes["delay"].max_s == 1.0
    assert parse_fault_command("set * delay=0.3").changes["delay"].delay_s == 0.3
    rate = parse_fault_command("set * rate=10:10:10").changes["rate"]  # not a TOML time
    assert (rate.msgs_per_s, rate.burst, rate.queue) == (10.0, 10, 10)
    off = parse_fault_command("set * rate=off violation=off duplicate=off")
    assert off.changes == {"duplicate": None, "violation": None, "rate": None}
    assert parse_fault_command("clear") == ClearFaults("*")
    assert parse_fault_command("show leader->*") == ShowFaults("leader->*")


@pytest.mark.parametrize(
    "line",
    [
        "set 'leader->f1' loss=0.3 delay=uniform:0:0.5",
        "set * loss=gilbert_elliott:0.05:0.25:1:0 duplicate=0.1 corrupt=0.01",
        "set * violation=0.05:uniform:0.1:0.5 rate=20:2:0 fifo=on partition=off",
        "set * delay=normal:0.4:0.1:0:1 exceed_bound=on",
        "set * delay=pareto:0.05:0.1:2:1 loss=off",
        "set * delay=uniform_steps:0:10",
    ],
)
def test_compact_form_round_trips(line):
    cmd = parse_fault_command(line)
    again = parse_fault_command(f"set * {compact_changes(cmd.changes)}")
    assert again.changes == cmd.changes


@pytest.mark.parametrize(
    ("line", "reason"),
    [
        ("", "empty command"),
        ("drop *", "unknown command 'drop'"),
        ("set", "set needs a PATTERN"),
        ("set leader->f1", "set needs a PATTERN"),
        ("set 'leader->f1 loss=0.3", "cannot split"),
        ("set leader-f1 loss=0.3", "is not a link pattern"),
        ("set * lose=0.3", "'lose': no such field"),
        ("set * loss", "expected FIELD=VALUE"),
        ("set * loss=0.3 loss=0.2", "loss: given twice"),
        ("set * loss=1.3", "loss.p: Input should be less than or equal to 1"),
        ("set * loss=burst:0.3", "'burst': unknown model"),
        ("set * delay=gamma:1:2", "'gamma': unknown dist"),
        ("set * delay=uniform:0.5:0.1", "delay: min_s 0.5 > max_s 0.1"),
        ("set * delay=uniform:0:1:2", "uniform: at most 2 values"),
        ("set * delay=off", "delay: a link always has a delay"),
        ("set * delay=normal:0.3:nan:0:1", "delay.std_s"),
        ("""set * 'delay={dist="empirical",file="d.csv"}'""", "delay.file: no files here"),
        ("set * delay={dist=uniform}", "is not valid TOML"),
        ("set * violation=0.05", "violation: give P:EXTRA_S"),
        ("set * rate=0", "rate.msgs_per_s"),
        ("set * fifo=maybe", "fifo: Input should be a valid boolean"),
        ("set * duplicate=10:30:00", "duplicate: Input should be a valid number"),
        ("set * violation=0.1:bogus:1", "'bogus': unknown dist"),
        ("clear a->b c->d", "at most one PATTERN"),
        ("x" * 5000, "longer than"),
    ],
)
def test_bad_commands_are_refused_with_a_reason(line, reason):
    with pytest.raises(FaultCommandError) as exc:
        parse_fault_command(line)
    assert reason in str(exc.value) and "\n" not in str(exc.value)
    reply = control().execute(line)
    assert reply["ok"] is False and reason in reply["error"]
    json.dumps(reply)


def test_a_refused_command_changes_nothing():
    """The first link would accept the delay (it may exceed the bound), the others not:
    the command is refused as a whole and no link changes."""
    fc = control({**NET, "links": [{"match": "leader->f1", "exceed_bound": True}]})
    twin = control({**NET, "links": [{"match": "leader->f1", "exceed_bound": True}]})
    fc.execute("set leader->f2 loss=0.5")
    twin.execute("set leader->f2 loss=0.5")
    reply = fc.execute("set * delay=constant:1.5 duplicate=0.5")
    assert reply["ok"] is False
    assert reply["error"].startswith("delay: link leader->f2 delays [1.5, 1.5] s leave")
    assert {n: o.keys() for n, o in fc.overrides.items()} == {
        "leader->f1": set(),
        "leader->f2": {"loss"},
        "leader->f3": set(),
    }
    for name in ("leader->f1", "leader->f2", "leader->f3"):
        assert send(_named(fc)[name], 200) == send(_named(twin)[name], 200)
    assert fc.execute("set * delay=constant:1.5 exceed_bound=on")["ok"]  # said so: accepted
    assert fc.execute("set nobody->f1 loss=0.1")["error"].startswith("'nobody->f1' matches no link")


def _named(fc: FaultControl) -> dict:
    return {lk.name: lk for lk in fc.links.values()}


def test_set_takes_effect_for_messages_sent_after_it_and_clear_restores():
    fc = control()
    lk = _named(fc)["leader->f1"]
    before = [lk.transmit(k * 0.1, b"m") for k in range(10)]
    in_flight = before[-1]
    reply = fc.execute("set leader->f1 loss=1", now_s=1.0)
    assert reply["ok"] and reply["links"] == ["leader->f1"]
    assert reply["message"] == "set leader->f1 (leader->f1): loss=bernoulli:1"
    assert all(lk.transmit(1.0 + k * 0.1, b"m") == [] for k in range(10))
    assert in_flight  # what was already scheduled keeps its delivery
    assert _named(fc)["leader->f2"].transmit(2.0, b"m")  # other links untouched
    fc.execute("set leader->* duplicate=1")  # layers merge: loss stays
    assert lk.transmit(2.1, b"m") == [] and len(_named(fc)["leader->f2"].transmit(2.1, b"m")) == 2
    assert fc.execute("clear leader->f1")["links"] == ["leader->f1"]
    assert all(len(lk.transmit(3.0 + k * 0.1, b"m")) == 1 for k in range(10))
    assert fc.overrides["leader->f2"] == {"duplicate": 1.0}
    fc.execute("clear")
    assert not any(fc.overrides.values())


def test_run_time_overrides_sit_on_top_of_fault_windows():
    window = {"match": "leader->f1", "at_s": 5.0, "for_s": 5.0, "partition": True}
    fc = control({**NET, "faults": [window]})
    lk = _named(fc)["leader->f1"]
    fc.execute("set leader->f1 duplicate=1")
    assert lk.transmit(6.0, b"m") == []  # the window still partitions
    assert len(lk.transmit(11.0, b"m")) == 2
    fc.execute("set leader->f1 partition=off")
    assert len(lk.transmit(7.0, b"m")) == 2  # the operator's latest word wins


def test_show_and_stats_are_plain_serializable_dicts():
    fc = control()
    fc.execute("set leader->f1 loss=0.5 corrupt=0.5 duplicate=0.5")
    for k in range(400):
        for lk in fc.links.values():
            lk.transmit(k * 0.1, b"payload-bytes")
    stats = json.loads(json.dumps(fc.stats()))
    s = stats["leader->f1"]
    assert s["sent"] == 400 and 150 < s["dropped_loss"] < 250
    assert s["sent"] == s["delivered"] - s["duplicated"] + s["dropped"]
    assert s["corrupted"] > 0 and stats["leader->f2"]["dropped"] == 0
    hist = stats["leader->f2"]["delay_hist"]
    assert hist["bin_s"] == pytest.approx(0.01)
    assert {round(edge / 0.1) for edge, _ in hist["bins"]} <= set(range(11))
    assert sum(n for _, n in hist["bins"]) == stats["leader->f2"]["delivered"] == 400
    shown = json.loads(json.dumps(fc.execute("show leader->f1", now_s=3.0)))
    desc = shown["links"]["leader->f1"]
    assert desc["overrides"] == {"loss": "bernoulli:0.5", "corrupt": "0.5", "duplicate": "0.5"}
    assert desc["now"]["loss"] == "bernoulli:0.5" and desc["now"]["delay"] == "uniform_steps:0:10"
    assert desc["stats"] == s


def test_the_same_commands_replay_the_same_traffic():
    def run() -> list:
        lks = links(NET, seed=4)
        fc = FaultControl({(lk.sender, lk.receiver): lk for lk in lks.values()}, scenario(NET))
        out = []
        for k in range(300):
            if k == 100:
                fc.execute("set * loss=gilbert_elliott:0.1:0.3 corrupt=0.2")
            out.append(lks["leader->f1"].transmit(k * 0.1, b"abc"))
        return out

    assert run() == run()
