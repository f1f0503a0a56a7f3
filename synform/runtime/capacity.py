"""What a fleet costs this machine, estimated before it starts (docs/validity.md).

The per-robot costs are the ones measured with ``synform bench scale`` on the 2-core
development machine at 10 Hz (docs/architecture.md, "Scaling": an agent ≈ 1.4 ms of CPU
per instant, the world ≈ 0.19 % and the emulator ≈ 0.23 % of a core per robot at
N = 100). A process's work goes with its instants, so the costs scale with the rate.
"""

from __future__ import annotations

import os

AGENT_PCT = 1.4  # % of one core per robot at 10 Hz
WORLD_PCT = 0.19
EMULATOR_PCT = 0.23
MEASURED_HZ = 10.0
# The share of the usable cores a fleet may plan on: beyond it, wake-ups queue behind each
# other and the run's timing goes (at N = 100, 1.8 of 2 cores: 0 of 6 runs held).
USABLE_SHARE = 0.8


def usable_cores() -> int:
    """The cores this process may run on (its affinity, else every core)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def cores_needed(robots: int, period_s: float) -> float:
    """The fleet's CPU (agents, world, emulator) in cores, from the measured costs."""
    return robots * (AGENT_PCT + WORLD_PCT + EMULATOR_PCT) / 100.0 / (period_s * MEASURED_HZ)


def overload_warning(robots: int, period_s: float, cores: int | None = None) -> str | None:
    """A one-line warning when the fleet needs more than this machine can give; else None."""
    cores = usable_cores() if cores is None else cores
    need = cores_needed(robots, period_s)
    if need <= USABLE_SHARE * cores:
        return None
    return (
        f"{robots} robots need ≈ {need:.1f} cores at {1 / period_s:g} Hz; this machine has "
        f"{cores}: expect an invalid run, or use --emulators/several hosts, or synform sim"
    )
