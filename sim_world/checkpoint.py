"""World checkpoints (pure): the state a restarted world process resumes its run from.

A :class:`Checkpointer` turns the world's core (``GroundTruth``: the robots' poses, held
commands, the sample grid, every tick so far, the events; ``Watchdog``: liveness, silences,
counts) plus what the shell keeps (plain values: the chaos record, its drop counts, its
clock) into plain values: a journal chunk per checkpoint (what the record gained) and a
head (the rest); :func:`restore` turns a head and the chunks before it back into the
world, or raises :class:`CheckpointError` naming what is wrong. Restored, the world
continues exactly as if it had never stopped (``tests/test_world_checkpoint.py``). Files
are the shell's (``synform/observe/checkpoint_file.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from synform.sim_world.ground_truth import GroundTruth, Mark
from synform.sim_world.run_spec import RunSpec
from synform.sim_world.watchdog import Watchdog

FORMAT = 2  # bumped whenever the state's shape changes: an older checkpoint is refused


class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed; the message names the part that is wrong."""


def _mark0() -> Mark:
    return {"samples": 0, "events": 0, "ticks": {}}


class Checkpointer:
    """The successive checkpoints of one run. Each is a journal chunk (what the record
    gained since the previous one, final: the journal only grows) and a head (everything
    else, small, replacing the previous head); both cost what changed, not the run so far."""

    def __init__(self, scenario_id: str, chunks: int = 0, mark: Mark | None = None) -> None:
        self.scenario_id = scenario_id  # the shell's name for the validated scenario
        self.chunks = chunks  # in the journal so far
        self.mark = mark or _mark0()

    def take(
        self, gt: GroundTruth, dog: Watchdog, shell: Mapping[str, Any]
    ) -> tuple[Callable[[], dict[str, Any]], dict[str, Any]]:
        """(what builds the next journal chunk, the head), as plain values, copies or
        immutable: both can be built and encoded while the world goes on."""
        chunk, head, self.mark = gt.state(self.mark)
        self.chunks += 1
        return chunk, {
            "format": FORMAT,
            "run": {"scenario": self.scenario_id, "robots": gt.spec.order()},
            "journal": {"chunks": self.chunks, "mark": self.mark},
            "ground_truth": head,
            "watchdog": dog.state(),
            "shell": dict(shell),
        }


@dataclass
class Restored:
    gt: GroundTruth
    watchdog: Watchdog
    shell: dict[str, Any]  # what the shell put in, as it put it
    checkpointer: Checkpointer  # goes on journaling where the restored one stopped


def restore(spec: RunSpec, head: object, chunks: list, scenario_id: str) -> Restored:
    """The world of a run of ``spec`` (scenario ``scenario_id``) that a head and the
    journal's chunks before it (in order) describe."""
    if not isinstance(head, dict):
        raise CheckpointError(f"not a checkpoint: a map expected, got {type(head).__name__}")
    if head.get("format") != FORMAT:
        raise CheckpointError(f"format: {head.get('format')!r}, this world reads {FORMAT}")
    run = head.get("run")
    if not isinstance(run, dict) or run.get("scenario") != scenario_id:
        raise CheckpointError("run.scenario: the checkpoint is of another scenario")
    if run.get("robots") != spec.order():
        raise CheckpointError(
            f"run.robots: the checkpoint has {run.get('robots')!r}, the scenario {spec.order()!r}"
        )
    journal = head.get("journal")
    if not isinstance(journal, dict) or journal.get("chunks") != len(chunks):
        raise CheckpointError(f"journal.chunks: the head does not describe {len(chunks)} chunks")
    robots = tuple(spec.order())
    try:
        gt = GroundTruth.from_state(spec, chunks, head["ground_truth"])
        sealed = {r: sum(len(c["ticks"].get(r, ())) for c in chunks) for r in robots}
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CheckpointError(f"ground_truth: {type(exc).__name__}: {exc}") from None
    mark = {"samples": len(gt.samples.t_s), "events": len(gt.events), "ticks": sealed}
    if journal.get("mark") != mark:
        raise CheckpointError("journal.mark: the chunks do not hold what the head says")
    try:
        dog = Watchdog.from_state(robots, spec.period_s, head["watchdog"])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CheckpointError(f"watchdog: {type(exc).__name__}: {exc}") from None
    shell = head.get("shell")
    if not isinstance(shell, dict):
        raise CheckpointError("shell: a map expected")
    return Restored(gt, dog, shell, Checkpointer(scenario_id, len(chunks), mark))
