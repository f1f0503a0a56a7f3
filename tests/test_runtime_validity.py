"""A real-time run judges its own validity (docs/validity.md): an emulator that stalls on
purpose makes the run invalid in the stall's window, with the right reason and the exit
code of ``--require-valid``; a small run without one is valid wherever the machine was not
saturated.

The stall (``SYNFORM_TEST_EMULATOR_STALL=3:1``) holds the delivery thread 1 s from the
first delivery at or after T = 3 s. ``paper_4_1_line`` delays nothing (constant 0 s), so
every state its two links carry in that second is due on arrival and leaves at the
stall's end: ≈ 20 deliveries 0–1 s late, no draw involved. The window that receives them
breaks the bound (≥ 3 late, > 1 %), and its p99 is at least the second largest of them,
≈ 0.9 s: over 0.6 s whatever a loaded machine adds, and above anything the machine's own
stalls gave (0.08–0.34 s seen at load 10). Bounds checked: the window's time only
(within the stats' 1 s lag and the 2 s grain).
"""

from __future__ import annotations

import json
from pathlib import Path

from runtime_procs import synform

from synform.runtime.emulator_router import STALL_ENV
from synform.runtime.supervisor import EXIT_INVALID

LONG_RUN_S = 40  # two short fleets, start-up included (conftest)
DURATION_S = 8.0


def _up(procs, tmp_path: Path, name: str, env: dict[str, str]) -> tuple[int, str, dict]:
    out = tmp_path / f"{name}.json"
    args = synform("up", "paper_4_1_line", "--duration", str(DURATION_S), "--quiet",
                   "--json", str(out), "--require-valid")  # fmt: skip
    p = procs.start(args, env={**procs.env, **env})
    stdout, stderr = p.communicate(timeout=240)
    assert out.exists(), stderr
    return p.returncode, stdout, json.loads(out.read_text())


def test_a_stalled_emulator_makes_the_run_invalid_in_its_window(procs, tmp_path: Path) -> None:
    rc, stdout, m = _up(procs, tmp_path, "stalled", {STALL_ENV: "3:1"})
    v = m["validity"]
    assert rc == EXIT_INVALID and not v["valid"], v
    late = [r for r in v["reasons"] if r["what"] == "emulator delivery p99"]
    assert any(r["from_s"] <= 5.5 and r["to_s"] >= 4.0 and r["measured"] > 600 for r in late), v
    assert v["affected_fraction"] < 1.0, v  # a stall of 1 s is not the whole run
    assert "run INVALID over" in stdout and "emulator delivery p99" in stdout


def test_a_small_run_is_valid_where_the_machine_kept_up(procs, tmp_path: Path) -> None:
    """Valid; or, on a machine others saturate, every broken window is one the world saw
    the CPU saturated in (so the verdict names the machine, never the run itself)."""
    rc, stdout, m = _up(procs, tmp_path, "quiet", {})
    v = m["validity"]
    if v["valid"]:
        assert rc == 0 and "run valid" in stdout
        return
    assert rc == EXIT_INVALID
    for r in v["reasons"]:
        covered = any(c["from_s"] <= r["from_s"] and c["to_s"] >= r["to_s"] for c in v["causes"])
        assert covered, f"broken without a saturated machine: {r} ({v})"
