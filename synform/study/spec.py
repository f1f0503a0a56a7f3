"""The study file (docs/studies.md): what to compare, and the cells it expands to.

A study is one or more comparisons; each runs every scenario × variant × seed as a cell.
Everything that can be checked before a cell runs is checked here, so a typo costs no
simulation: the file's fields (one-line errors naming the field, like a scenario's), every
variant's ``set`` keys against every scenario it runs on (a key the scenario does not have
is an error naming the variant and the key), the resulting scenarios, and the chaos plan.
"""

from __future__ import annotations

import shlex
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from synform.scenario.chaos_plan import ChaosError, ChaosPlan, load_plan
from synform.scenario.fields import ScenarioError, format_error
from synform.scenario.loading import load_scenario, resolve_scenario
from synform.scenario.overrides import parse_override
from synform.scenario.schema import Scenario


class StudyError(ValueError):
    """A study that cannot run; the message is one line naming the field (or variant)."""


Name = Annotated[str, Field(pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.+-]*$", max_length=64)]
Seeds = Annotated[int, Field(ge=1, le=100_000)] | list[Annotated[int, Field(ge=0, le=2**32 - 1)]]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class VariantCfg(_Strict):
    name: Name
    description: str = ""
    set: tuple[str, ...] = ()  # --set overrides, applied to every scenario of the comparison


class _Shared(_Strict):
    """Keys a comparison may set for itself; unset, the study's top level applies."""

    seeds: Seeds | None = None
    metrics: tuple[str, ...] | None = None
    duration_s: Annotated[float, Field(gt=0.0, le=86_400.0)] | None = None
    chaos: str | None = None


class ComparisonCfg(_Shared):
    name: Name
    description: str = ""
    scenarios: Annotated[tuple[str, ...], Field(min_length=1)]
    variants: Annotated[tuple[VariantCfg, ...], Field(min_length=1)]
    baseline: str | None = None  # default: the first variant

    @model_validator(mode="after")
    def _names(self) -> ComparisonCfg:
        names = [v.name for v in self.variants]
        if len(set(names)) != len(names):
            raise ValueError(f"variants: names must be unique (got {', '.join(names)})")
        if self.baseline is not None and self.baseline not in names:
            raise ValueError(f"baseline: {self.baseline!r} is not a variant ({', '.join(names)})")
        return self


class StudyCfg(_Shared):
    """The file as written: one comparison at the top level, or ``[[comparisons]]``."""

    name: Name
    description: str = ""
    shell: Literal["sim", "up"] = "sim"  # up: one real-time run at a time, for small grids
    series: bool = True  # keep one seed's formation error per variant, for the overlay figure
    scenarios: tuple[str, ...] | None = None
    variants: tuple[VariantCfg, ...] | None = None
    baseline: str | None = None
    comparisons: tuple[ComparisonCfg, ...] | None = None

    @model_validator(mode="after")
    def _one_form(self) -> StudyCfg:
        top = self.scenarios is not None or self.variants is not None
        if self.comparisons is not None and (top or self.baseline is not None):
            raise ValueError("comparisons: give either [[comparisons]] or top-level scenarios")
        if self.comparisons is None and not top:
            raise ValueError("scenarios: missing (or give [[comparisons]])")
        if self.comparisons is not None:
            names = [c.name for c in self.comparisons]
            if len(set(names)) != len(names):
                raise ValueError(f"comparisons: names must be unique (got {', '.join(names)})")
        return self


@dataclass(frozen=True)
class Cell:
    """One simulation of a study: a resolved scenario (variant applied) and a seed."""

    comparison: str
    scenario: str  # as the study names it
    variant: str
    seed: int
    scn: Scenario
    duration_s: float
    chaos: ChaosPlan | None
    shell: str
    args: tuple[str, ...]  # the synform command that reruns it (``sim ...`` or ``up ...``)

    @property
    def replay(self) -> str:
        return shlex.join(["synform", *self.args])


@dataclass(frozen=True)
class Comparison:
    name: str
    description: str
    scenarios: tuple[str, ...]
    variants: tuple[VariantCfg, ...]
    baseline: str
    seeds: tuple[int, ...]
    metrics: tuple[str, ...]
    cells: tuple[Cell, ...]


@dataclass(frozen=True)
class Study:
    name: str
    description: str
    path: Path
    shell: str
    series: bool
    comparisons: tuple[Comparison, ...]

    @property
    def cells(self) -> list[Cell]:
        return [c for comp in self.comparisons for c in comp.cells]


def load_study(path: Path) -> Study:
    """Read, validate and expand a study file (``StudyError`` naming what is wrong)."""
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise StudyError(f"{path}: no such file") from None
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise StudyError(f"{path}: not valid TOML ({exc})") from None
    try:
        cfg = StudyCfg.model_validate(raw)
        comps = cfg.comparisons or (  # the top level is the one comparison
            ComparisonCfg(
                name=cfg.name,
                description=cfg.description,
                scenarios=cfg.scenarios or (),
                variants=cfg.variants or (),
                baseline=cfg.baseline,
            ),
        )
    except ValidationError as exc:
        raise StudyError(f"{path}: {format_error(exc)}") from None
    return Study(
        cfg.name,
        cfg.description,
        path,
        cfg.shell,
        cfg.series and cfg.shell == "sim",
        tuple(_expand(path, cfg, c) for c in comps),
    )


def _expand(path: Path, top: StudyCfg, comp: ComparisonCfg) -> Comparison:
    where = f"{path}: comparison {comp.name}" if top.comparisons else str(path)
    seeds = comp.seeds if comp.seeds is not None else top.seeds
    metrics = comp.metrics if comp.metrics is not None else top.metrics
    duration = comp.duration_s if comp.duration_s is not None else top.duration_s
    chaos = comp.chaos if comp.chaos is not None else top.chaos
    if seeds is None:
        raise StudyError(f"{where}: seeds: missing")
    if not metrics:
        raise StudyError(f"{where}: metrics: missing")
    seed_list = tuple(range(1, seeds + 1)) if isinstance(seeds, int) else tuple(seeds)
    if not seed_list or len(set(seed_list)) != len(seed_list):
        raise StudyError(f"{where}: seeds: give a count or a list of distinct seeds")
    cells = []
    for name in comp.scenarios:
        base_path = _scenario_path(path, name, where)
        base_scn = _load(base_path, (), f"{where}: scenarios")
        for v in comp.variants:
            _check_keys(base_scn, v, name, where)
            scn = _load(base_path, v.set, f"{where}: variant {v.name} on {name}")
            total = duration if duration is not None else scn.duration_s
            plan = _plan(path, chaos, scn, total, top.shell, where)
            for seed in seed_list:
                args = _args(top.shell, base_path, v.set, seed, total, plan and _rel(path, chaos))
                cells.append(Cell(comp.name, name, v.name, seed, scn, total, plan, top.shell, args))
    return Comparison(
        comp.name,
        comp.description,
        comp.scenarios,
        comp.variants,
        comp.baseline or comp.variants[0].name,
        seed_list,
        tuple(metrics),
        tuple(cells),
    )


def _rel(study: Path, name: str | None) -> Path | None:
    return None if name is None else study.parent / name


def _scenario_path(study: Path, name: str, where: str) -> Path:
    """A bundled name, or a path relative to the study file's folder."""
    candidate = study.parent / name
    try:
        return candidate if candidate.suffix == ".toml" else resolve_scenario(name)
    except ScenarioError as exc:
        raise StudyError(f"{where}: scenarios: {exc}") from None


def _load(path: Path, sets: tuple[str, ...], where: str) -> Scenario:
    try:
        return load_scenario(path, list(sets))
    except ScenarioError as exc:
        raise StudyError(f"{where}: {exc}") from None


def _check_keys(scn: Scenario, v: VariantCfg, scenario: str, where: str) -> None:
    """Every ``set`` key must name a value the scenario has (every default filled in): a
    key that ``--set`` would silently add (a misspelt robot, say) is an error here."""
    tree: Any = scn.model_dump()
    for item in v.set:
        try:
            keys, _ = parse_override(item)
        except ScenarioError as exc:
            raise StudyError(f"{where}: variant {v.name}: {exc}") from None
        node = tree
        for i, k in enumerate(keys):
            if isinstance(node, dict) and k in node:
                node = node[k]
            elif isinstance(node, (list, tuple)) and k.isdigit() and int(k) < len(node):
                node = node[int(k)]
            else:
                raise StudyError(
                    f"{where}: variant {v.name}: set {'.'.join(keys)}: scenario {scenario} "
                    f"has no {'.'.join(keys[: i + 1])}"
                )


def _plan(
    study: Path, chaos: str | None, scn: Scenario, total_s: float, shell: str, where: str
) -> ChaosPlan | None:
    if chaos is None:
        return None
    try:  # faults must lie within the run as it will be
        return load_plan(
            study.parent / chaos, scn.model_copy(update={"duration_s": total_s}), shell=shell
        )
    except ChaosError as exc:
        raise StudyError(f"{where}: chaos: {exc}") from None


def _args(
    shell: str,
    scenario: Path,
    sets: tuple[str, ...],
    seed: int,
    duration_s: float,
    chaos: Path | None,
) -> tuple[str, ...]:
    words = [shell, str(scenario), "--seed", str(seed), "--duration", repr(duration_s)]
    for s in sets:
        words += ["--set", s]
    if chaos is not None:
        words += ["--chaos", str(chaos)]
    return tuple(words)
