"""``synform``: entry point; each subcommand lives in its own module, imported only when
that subcommand runs (an agent process loads neither Rerun nor matplotlib)."""

from __future__ import annotations

import importlib

import click

from synform import __version__

COMMANDS = {  # name -> "module:attribute" of its click command
    "agent": "synform.cli.agent_cmd:agent",
    "bench": "synform.cli.bench_cmd:bench",
    "build-solver": "synform.cli.solver_cmd:build_solver",
    "deploy": "synform.cli.deploy_cmd:deploy",
    "explore": "synform.cli.explore_cmd:explore",
    "export": "synform.cli.export_cmd:export",
    "emulator": "synform.cli.emulator_cmd:emulator",
    "fault": "synform.cli.fault_cmd:fault",
    "monitor": "synform.cli.monitor_cmd:monitor",
    "protocol": "synform.cli.protocol_cmd:protocol",
    "report": "synform.cli.report_cmd:report",
    "ros2": "synform.cli.ros2_cmd:ros2",
    "scenario": "synform.cli.scenario_cmd:scenario",
    "sim": "synform.cli.sim_cmd:sim",
    "study": "synform.cli.study_cmd:study",
    "up": "synform.cli.up_cmd:up",
    "world": "synform.cli.world_cmd:world",
}


OPTIONAL = {  # -> extra
    "rerun": "monitor",
    "rerun_cli": "monitor",
    "matplotlib": "report",
    "rosbags": "ros2",
    "xxhash": "ros2",
}


def _needs_extra(exc: ModuleNotFoundError) -> str | None:
    """The extra that installs the module ``exc`` misses, if it is an optional one."""
    return OPTIONAL.get((exc.name or "").split(".")[0])


def _unavailable(name: str, exc: ModuleNotFoundError) -> click.Command:
    """Stands in for a subcommand whose optional dependency is missing: listed in the help,
    and running it raises the import error again (for :func:`main` to explain)."""

    @click.command(name, context_settings={"ignore_unknown_options": True}, add_help_option=False)
    @click.argument("args", nargs=-1, type=click.UNPROCESSED)
    def unavailable(args: tuple[str, ...]) -> None:
        raise exc

    unavailable.help = f"(not installed: pip install 'synform[{_needs_extra(exc)}]')"
    return unavailable


class LazyGroup(click.Group):
    """A group whose subcommands are imported on first use; one whose optional
    dependency is missing is still listed and explains itself when run."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*super().list_commands(ctx), *COMMANDS})

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name in COMMANDS and cmd_name not in self.commands:
            module, attr = COMMANDS[cmd_name].split(":")
            try:
                command = getattr(importlib.import_module(module), attr)
            except ModuleNotFoundError as exc:
                if _needs_extra(exc) is None:
                    raise
                command = _unavailable(cmd_name, exc)
            self.add_command(command, cmd_name)
        return super().get_command(ctx, cmd_name)


# show_default: every subcommand's --help names its defaults.
@click.group(
    cls=LazyGroup,
    context_settings={"help_option_names": ["-h", "--help"], "show_default": True},
)
@click.version_option(__version__, prog_name="synform")
def cli() -> None:
    """Decentralized formation control under delay and asynchronous clocks."""


def main() -> None:
    try:
        cli()
    except ModuleNotFoundError as exc:  # also raised by a command's own deferred import
        extra = _needs_extra(exc)
        if extra is None:
            raise
        from synform.cli.common import fail

        fail(
            f"{(exc.name or '').split('.')[0]} is not installed: pip install 'synform[{extra}]'", 1
        )


if __name__ == "__main__":
    main()
