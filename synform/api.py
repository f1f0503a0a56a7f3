"""synform's public plugin API: write a controller or a leader estimator, run it like a built-in.

Everything a plugin needs is here, and what is here is stable: a change that breaks a
plugin written against it bumps the major part of :data:`API_VERSION` (docs/plugins.md).

* A **controller** is built as ``factory(setup: ControllerSetup, **controller_params)`` and
  has ``control(view: ControlView) -> ControlOutput``; optionally ``counters`` (cumulative
  ints, reported per robot) and ``reset()``.
* A **leader estimator** is built as ``factory(delay: DelayParams, **delay_params)`` and has
  ``tick(step, local_time_s, inbox) -> LeaderEstimate``, ``reset()``, ``counters`` and
  ``epoch``; subclass :class:`LeaderSource` and implement ``_tick`` and ``reset`` to get
  the epoch handling and the counters.
* A **world model** (a robot's true motion) is built as
  ``factory(world: RobotWorld, **model_params)`` and has ``step(state: Motion, command,
  t_s, dt_s) -> Motion``; wrap :class:`Unicycle` to keep the motors' lag and the
  disturbances. Named ``world.model`` / ``robots.<id>.world.model`` (``synform.world_models``).
* A scenario names them ``robots.<id>.controller = "module:attr"`` (or an entry point of
  ``synform.controllers``), ``robots.<id>.delay_mode = "module:attr"`` (``synform.estimators``).
* :func:`simulate` runs a scenario in virtual time and returns its metrics.
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from synform.agents.delay.source import DelayParams, LeaderEstimate, LeaderSource, Status
from synform.agents.plugin_contract import (
    Bounds,
    Controller,
    ControllerSetup,
    ControlOutput,
    ControlView,
    LeaderEstimator,
)
from synform.assembly import check_plugins
from synform.messages import Received, Sensed, StateMsg
from synform.scenario.fields import ScenarioError
from synform.scenario.loading import load_scenario, resolve_scenario, scenario_from_dict
from synform.scenario.overrides import apply_overrides
from synform.scenario.plugins import CONTROLLERS, ESTIMATORS, WORLD_MODELS, Kind, Plugin, resolve
from synform.sim.simulator import simulate as _simulate
from synform.sim_world.disturbances import Disturbance
from synform.sim_world.motors import MotorParams
from synform.sim_world.world_models import Motion, RobotWorld, Unicycle, WorldModel

log = logging.getLogger("synform.api")

API_VERSION = "1.1.0"  # semver: a plugin-breaking change is a major bump

__all__ = [
    "API_VERSION",
    "CONTROLLERS",
    "ESTIMATORS",
    "WORLD_MODELS",
    "Bounds",
    "ControlOutput",
    "ControlView",
    "Controller",
    "ControllerSetup",
    "DelayParams",
    "Disturbance",
    "Kind",
    "LeaderEstimate",
    "LeaderEstimator",
    "LeaderSource",
    "Motion",
    "MotorParams",
    "Plugin",
    "Received",
    "RobotWorld",
    "ScenarioError",
    "Sensed",
    "StateMsg",
    "Status",
    "Unicycle",
    "WorldModel",
    "resolve",
    "simulate",
]


def simulate(
    scenario: str | Path | dict[str, Any],
    overrides: Sequence[str] = (),
    seed: int | None = None,
    duration_s: float | None = None,
) -> dict[str, Any]:
    """Run ``scenario`` in virtual time; its metrics JSON (docs/metrics.md) as a dict.

    ``scenario``: a bundled name, a ``.toml`` path (``plugin_paths`` relative to it) or a
    parsed scenario; ``overrides``: ``--set`` items (``"robots.f1.controller_params.kp=2"``);
    ``seed`` and ``duration_s`` default to the scenario's. Same scenario and seed, same
    metrics (solve times aside). A scenario or plugin that cannot run raises
    :class:`ScenarioError` naming the field; a plugin that raises during the run stops its
    robot (``counters.plugin_errors``; a world model's: ``counters.world_model_errors``),
    its traceback logged once on ``synform.api``.
    """
    if isinstance(scenario, dict):
        scn = scenario_from_dict(apply_overrides(copy.deepcopy(scenario), list(overrides)))
    else:
        scn = load_scenario(resolve_scenario(str(scenario)), list(overrides))
    check_plugins(scn)
    result = _simulate(scn, seed=seed, duration_s=duration_s)
    for rid, tb in result.plugin_tracebacks.items():
        log.error("%s: a plugin raised; safe stop (plugin_errors)\n%s", rid, tb)
    for rid, tb in result.world_model_tracebacks.items():
        log.error("%s: its world model raised; stopped (world_model_errors)\n%s", rid, tb)
    return result.metrics
