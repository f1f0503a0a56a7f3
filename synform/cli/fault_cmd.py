"""``synform fault``: read and change a running emulator's link faults (``docs/network.md``).

The words after the options are joined back into one command line (``shlex.join``) and
sent to the emulator's ``emulator/faults`` queryable, which checks it completely and
applies it, or refuses it and changes nothing. In a mesh of emulator shards every shard
answers (each checks and applies the command alike): ``show`` joins the links each one
delays. Exit codes: 0 applied (or shown), 2 refused (one line with the reason), 1 no
emulator answered.
"""

from __future__ import annotations

import json
from collections.abc import Mapping

import click
from rich.table import Table

from synform import wire
from synform.cli.common import EXIT_CONFIG, console, fail
from synform.cli.runtime_common import EXIT_RUNTIME, connect_option, fleet_option, runtime_errors
from synform.observe.summary import LINK_COLUMNS
from synform.runtime.emulator_router import ask_faults
from synform.runtime.transport import Bus, TransportError, check_endpoint


@click.group("fault")
@connect_option
@fleet_option
@click.option(
    "--timeout",
    "timeout_s",
    type=click.FloatRange(min=0.1),
    default=5.0,
    show_default=True,
    help="Seconds to reach the router and get the emulator's answer.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the emulator's reply as JSON.")
@click.pass_context
def fault(ctx: click.Context, endpoint: str, fleet: str, timeout_s: float, as_json: bool) -> None:
    """Change or show the faults of the emulator at ENDPOINT while it runs."""
    ctx.obj = {"endpoint": endpoint, "fleet": fleet, "timeout_s": timeout_s, "json": as_json}


@fault.command("set")
@click.argument("pattern")
@click.argument("fields", nargs=-1, required=True)
@click.pass_obj
def set_(opts: dict, pattern: str, fields: tuple[str, ...]) -> None:
    """Override FIELD=VALUE on the links PATTERN matches ('leader->f1', '*->f3', '*')."""
    _send(opts, ["set", pattern, *fields])


@fault.command("clear")
@click.argument("pattern", required=False)
@click.pass_obj
def clear(opts: dict, pattern: str | None) -> None:
    """Back to the scenario's configuration on PATTERN (default: every link)."""
    _send(opts, ["clear", *([pattern] if pattern else [])])


@fault.command("show")
@click.argument("pattern", required=False)
@click.pass_obj
def show(opts: dict, pattern: str | None) -> None:
    """The settings in force and the counters of the links PATTERN matches."""
    _send(opts, ["show", *([pattern] if pattern else [])])


@runtime_errors
def _send(opts: dict, words: list[str]) -> None:
    endpoint, fleet, timeout_s = opts["endpoint"], opts["fleet"], opts["timeout_s"]
    check_endpoint(endpoint)
    key = wire.key_emulator_faults(fleet)
    try:
        bus = Bus.client([endpoint], timeout_s)
    except TransportError as exc:
        fail(f"no emulator at {endpoint}: {exc}", EXIT_RUNTIME)
    with bus:
        try:
            decoded = ask_faults(bus, fleet, words, timeout_s)
        except wire.WireError as exc:
            fail(f"{key}: malformed reply ({exc})", EXIT_RUNTIME)
    if not decoded:
        fail(f"no emulator answered on {key} at {endpoint} within {timeout_s:g} s", EXIT_RUNTIME)
    reply = next((r for r in decoded if not r["ok"]), decoded[0])
    if reply["ok"] and reply["command"] == "show":
        reply["links"] = {k: v for r in decoded for k, v in r["links"].items()}
    if opts["json"]:
        console.print_json(json.dumps(reply))
    if not reply["ok"]:
        fail(reply["message"], EXIT_CONFIG)
    if opts["json"]:
        return
    if reply["command"] == "show":
        console.print(settings_table(reply["links"]))
        console.print(stats_table(reply["links"]))
    else:
        console.print(reply["message"], highlight=False, soft_wrap=True)


def settings_table(links: Mapping[str, Mapping]) -> Table:
    """Per link: its run-time overrides and the configuration a message sent now meets."""
    t = Table(title="link settings (now)")
    t.add_column("link")
    t.add_column("overrides")
    fields = [k for k in next(iter(links.values())).get("now", {}) if k != "t_s"]
    for f in fields:
        t.add_column(f)
    for name, d in links.items():
        over = " ".join(f"{k}={v}" for k, v in d["overrides"].items()) or "-"
        now = d.get("now", {})
        t.add_row(name, over, *(now.get(f, "-") for f in fields))
    windows = max(len(d["schedule"]) for d in links.values()) - 1
    if windows:
        t.caption = f"the scenario changes some links later ({windows} fault window(s)); --json"
    return t


def stats_table(links: Mapping[str, Mapping]) -> Table:
    """Per link: counters since the emulator started and the delays of delivered copies."""
    t = Table(title="link stats")
    t.add_column("link")
    for col in (*LINK_COLUMNS, "delay min/mean/max s"):
        t.add_column(col.replace("dropped_", "drop ").replace("_", " "), justify="right")
    for name, d in links.items():
        st = d["stats"]
        dl = st["delay_s"]
        delays = "/".join("-" if dl[q] is None else f"{dl[q]:.3f}" for q in ("min", "mean", "max"))
        t.add_row(name, *(str(st[c]) for c in LINK_COLUMNS), delays)
    return t
