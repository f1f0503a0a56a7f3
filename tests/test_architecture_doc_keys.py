"""docs/scenario.md and docs/metrics.md list every key the data can carry, and nothing else.

The lists are the ```keys blocks of the docs (tests/doc_keys.py); scenario keys are
checked against the scenario model's JSON Schema (what the served scenario can carry) and
the bundled scenarios as served; metrics keys against real runs of the sim shell here and
of the distributed shell in tests/test_runtime_conformance.py.
"""

from __future__ import annotations

import json
import subprocess
from typing import Any

from doc_keys import check_metrics_keys, data_paths, declared, free_maps, normalise, prefixes
from runtime_procs import synform

from synform.scenario.loading import bundled_scenarios, load_scenario
from synform.wire.schemas import load_schema


def _schema_paths(schema: dict[str, Any]) -> tuple[set[str], set[str]]:
    """(every path the schema names, the paths of objects that take any key)."""
    defs = schema.get("$defs", {})
    paths: set[str] = set()
    open_: set[str] = set()

    def walk(s: dict[str, Any], prefix: str, seen: tuple[str, ...]) -> None:
        if "$ref" in s:
            name = s["$ref"].rsplit("/", 1)[-1]
            if name not in seen:
                walk(defs[name], prefix, (*seen, name))
            return
        for sub in (*s.get("anyOf", ()), *s.get("oneOf", ()), *s.get("allOf", ())):
            walk(sub, prefix, seen)
        for k, sub in s.get("properties", {}).items():
            p = f"{prefix}.{k}" if prefix else k
            paths.add(p)
            walk(sub, p, seen)
        extra = s.get("additionalProperties")
        if extra is True:
            open_.add(prefix)
        elif isinstance(extra, dict):
            paths.add(f"{prefix}.<*>")
            walk(extra, f"{prefix}.<*>", seen)
        if isinstance(s.get("items"), dict):
            walk(s["items"], f"{prefix}.[]", seen)

    walk(schema, "", ())
    return paths, open_


def test_scenario_md_lists_every_key_the_served_scenario_can_carry() -> None:
    docs = normalise(declared("scenario.md"))
    model, open_ = _schema_paths(load_schema("scenario_body"))
    assert not model - docs, f"scenario keys missing from docs/scenario.md: {sorted(model - docs)}"
    beyond = {p for p in docs - model if not any(p.startswith(f"{o}.") for o in open_)}
    assert not beyond, f"docs/scenario.md lists keys the scenario cannot carry: {sorted(beyond)}"
    free = free_maps(docs)
    for name, path in bundled_scenarios().items():
        served = {
            _open_key(p, open_)
            for p in data_paths(load_scenario(path).model_dump(mode="json"), free)
        }
        missing = served - {None} - prefixes(docs)
        assert not missing, f"{name}: keys not in docs/scenario.md: {missing}"


def _open_key(path: str, open_: set[str]) -> str | None:
    """An open object's own key as documented (``<*>`` unless named); deeper: None (its
    value is a per-link field, documented with the network table)."""
    for o in open_:
        if path.startswith(f"{o}."):
            key, *deeper = path[len(o) + 1 :].split(".")
            if deeper:
                return None
            named = {"match", "at_s", "for_s"}
            return path if key in named else f"{o}.<*>"
    return path


def test_metrics_md_lists_every_key_a_sim_run_emits(tmp_path) -> None:
    out = tmp_path / "m.json"
    subprocess.run(
        synform("sim", "paper_4_2", "--duration", "12", "--json", str(out), "--quiet"),
        check=True, capture_output=True,
    )  # fmt: skip
    check_metrics_keys(json.loads(out.read_text()), "sim")
