"""Every command's --help names its defaults: a value default is shown by click
(``show_default`` on the root group), and an option without one says what happens
without it."""

from __future__ import annotations

import click
from click.testing import CliRunner

from synform.cli.main import cli


def _commands(group: click.Group, ctx: click.Context, path: tuple[str, ...] = ()):
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        assert cmd is not None
        yield (*path, name), cmd
        if isinstance(cmd, click.Group):
            yield from _commands(cmd, click.Context(cmd, parent=ctx), (*path, name))


def test_every_option_names_its_default() -> None:
    ctx = click.Context(cli)
    missing = []
    for path, cmd in _commands(cli, ctx):
        for p in cmd.params:
            if not isinstance(p, click.Option) or p.hidden or p.name in ("help", "version"):
                continue
            if p.is_flag or p.multiple or p.required:
                continue
            if p.default is None and "default" not in (p.help or "").lower():
                missing.append(f"synform {' '.join(path)} {p.opts[0]}")
    assert not missing, "options whose --help names no default:\n" + "\n".join(missing)


def test_help_shows_value_defaults() -> None:
    out = " ".join(CliRunner().invoke(cli, ["up", "--help"]).output.split())
    assert "[default: 90.0; x>=1]" in out  # --start-timeout
    out = " ".join(CliRunner().invoke(cli, ["agent", "--help"]).output.split())
    assert "[default: tcp/127.0.0.1:7447]" in out  # --connect
