"""World checkpoints (pure): the state a restarted world process resumes its run from.

:func:`checkpoint` turns the world's core (``GroundTruth``: the robots' poses, held
commands, the sample grid, every tick so far, the events; ``Watchdog``: liveness, silences,
counts) plus what the shell keeps (plain values: the chaos record, its drop counts, its
clock) into one map of plain values; :func:`restore` turns it back, or raises
:class:`CheckpointError` naming what is wrong. Restored, the world continues exactly as if
it had never stopped (``tests/test_world_checkpoint.py``). Files are the shell's
(``synform/observe/checkpoint_file.py``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from synform.sim_world.ground_truth import GroundTruth
from synform.sim_world.run_spec import RunSpec
from synform.sim_world.watchdog import Watchdog

FORMAT = 1  # bumped whenever the state's shape changes: an older checkpoint is refused


class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed; the message names the part that is wrong."""


@dataclass
class Restored:
    gt: GroundTruth
    watchdog: Watchdog
    shell: dict[str, Any]  # what the shell put in, as it put it


def checkpoint(
    gt: GroundTruth, dog: Watchdog, shell: Mapping[str, Any], scenario_id: str
) -> dict[str, Any]:
    """The whole state of a run of the scenario ``scenario_id`` (the shell's name for the
    validated scenario, a digest) as plain values; lists are shared with ``gt``: encode it
    before the world changes."""
    return {
        "format": FORMAT,
        "run": {"scenario": scenario_id, "robots": gt.spec.order()},
        "ground_truth": gt.state(),
        "watchdog": dog.state(),
        "shell": dict(shell),
    }


def restore(spec: RunSpec, state: object, scenario_id: str) -> Restored:
    """The world :func:`checkpoint` described, for a run of ``spec`` (scenario ``scenario_id``)."""
    if not isinstance(state, dict):
        raise CheckpointError(f"not a checkpoint: a map expected, got {type(state).__name__}")
    if state.get("format") != FORMAT:
        raise CheckpointError(f"format: {state.get('format')!r}, this world reads {FORMAT}")
    run = state.get("run")
    if not isinstance(run, dict) or run.get("scenario") != scenario_id:
        raise CheckpointError("run.scenario: the checkpoint is of another scenario")
    if run.get("robots") != spec.order():
        raise CheckpointError(
            f"run.robots: the checkpoint has {run.get('robots')!r}, the scenario {spec.order()!r}"
        )
    robots = tuple(spec.order())
    try:
        gt = GroundTruth.from_state(spec, state["ground_truth"])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CheckpointError(f"ground_truth: {type(exc).__name__}: {exc}") from None
    if set(gt.world.robots) != set(robots) or set(gt.samples.poses) != set(robots):
        raise CheckpointError("ground_truth.world: not the scenario's robots")
    try:
        dog = Watchdog.from_state(robots, spec.period_s, state["watchdog"])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CheckpointError(f"watchdog: {type(exc).__name__}: {exc}") from None
    shell = state.get("shell")
    if not isinstance(shell, dict):
        raise CheckpointError("shell: a map expected")
    return Restored(gt, dog, shell)
