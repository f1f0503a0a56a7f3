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
    "emulator": "synform.cli.emulator_cmd:emulator",
    "fault": "synform.cli.fault_cmd:fault",
    "monitor": "synform.cli.monitor_cmd:monitor",
    "protocol": "synform.cli.protocol_cmd:protocol",
    "report": "synform.cli.report_cmd:report",
    "scenario": "synform.cli.scenario_cmd:scenario",
    "sim": "synform.cli.sim_cmd:sim",
    "study": "synform.cli.study_cmd:study",
    "up": "synform.cli.up_cmd:up",
    "world": "synform.cli.world_cmd:world",
}


class LazyGroup(click.Group):
    """A group whose subcommands are imported on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*super().list_commands(ctx), *COMMANDS})

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name in COMMANDS and cmd_name not in self.commands:
            module, attr = COMMANDS[cmd_name].split(":")
            self.add_command(getattr(importlib.import_module(module), attr), cmd_name)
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
    cli()


if __name__ == "__main__":
    main()
