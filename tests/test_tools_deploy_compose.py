"""The generated compose file parses, matches its scenario, and the checked-in
deploy/compose.yaml is exactly what `synform deploy compose configs/default.toml` writes.
These tests check files; deploy/ci_containers.sh builds the images and runs the file."""

from __future__ import annotations

import hashlib
import re
import shlex
import tomllib
from pathlib import Path

import click
import pytest
import yaml

from synform.cli.deploy_cmd import compose_text
from synform.cli.main import cli
from synform.scenario.loading import bundled_scenarios, load_scenario, scenario_from_dict
from synform.scenario.schema import Scenario
from synform.tools.deploy_compose import (
    ENVIRONMENT,
    IMAGE,
    LISTEN_ENDPOINT,
    MONITOR_IMAGE,
    MONITOR_TARGET,
    ROUTER_ENDPOINT,
    SCENARIO_DIR,
    ScenarioSource,
    compose,
    compose_yaml,
)

REPO = Path(__file__).resolve().parents[1]
CHECKED_IN = REPO / "deploy" / "compose.yaml"


@pytest.fixture
def in_repo(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(REPO)


def _arg(command: list[str], flag: str) -> str:
    return command[command.index(flag) + 1]


def test_the_checked_in_compose_file_is_the_generated_one(in_repo: None) -> None:
    expected = compose_text("configs/default.toml", (), REPO / "deploy")
    assert CHECKED_IN.read_text() == expected, (
        "deploy/compose.yaml is stale: run "
        "`synform deploy compose configs/default.toml --out deploy/compose.yaml`"
    )


def test_the_compose_file_matches_its_scenario(configs: Path) -> None:
    scn = load_scenario(configs / "default.toml")
    doc = yaml.safe_load(CHECKED_IN.read_text())
    services = doc["services"]
    assert set(services) == {"emulator", "world", "monitor", *(f"agent-{r}" for r in scn.robots)}
    meta = doc["x-synform"]
    assert (
        meta["scenario_sha256"]
        == hashlib.sha256((configs / "default.toml").read_bytes()).hexdigest()
    )
    assert meta["robots"] == list(scn.robots) and meta["fleet"] == scn.fleet

    emulator = services["emulator"]["command"]
    assert emulator[0] == "emulator" and _arg(emulator, "--listen") == LISTEN_ENDPOINT
    host, container, mode = services["emulator"]["volumes"][0].split(":")
    assert (CHECKED_IN.parent / host).resolve() == (configs / "default.toml").resolve()
    assert container == _arg(emulator, "--scenario") == f"{SCENARIO_DIR}/default.toml"
    assert mode == "ro"
    assert [n for n, s in services.items() if "ports" in s] == ["emulator"]
    assert services["emulator"]["ports"] == ["127.0.0.1:7447:7447"]

    assert "name" not in doc  # docker-compose 1.29 rejects it: the project comes from -p
    assert re.fullmatch(r"[a-z0-9][a-z0-9_-]*", meta["project"])
    assert f"-p {meta['project']} -f <this file> up" in CHECKED_IN.read_text()
    assert services["monitor"]["image"] == MONITOR_IMAGE
    assert services["monitor"]["build"]["target"] == MONITOR_TARGET
    assert "--require-settle" in services["world"]["command"]
    for name, svc in services.items():
        assert svc["environment"] == ENVIRONMENT, name
        assert "network_mode" not in svc and svc["networks"] == ["fleet"], name
        if name != "monitor":
            assert svc["image"] == IMAGE and "target" not in svc["build"], name
        if name == "emulator":
            continue
        cmd = svc["command"]
        assert _arg(cmd, "--connect") == ROUTER_ENDPOINT == "tcp/emulator:7447", name
        assert _arg(cmd, "--fleet") == scn.fleet, name
        assert svc["depends_on"] == ["emulator"], name
        if name.startswith("agent-"):
            assert cmd[0] == "agent" and _arg(cmd, "--robot") == name.removeprefix("agent-")
            # The skew is the scenario's (fetched from the emulator), never a second copy.
            assert "--clock-offset" not in cmd and "--clock-drift-ppm" not in cmd


def test_every_agent_comment_states_the_scenarios_clock(configs: Path) -> None:
    scn = load_scenario(configs / "default.toml")
    text = CHECKED_IN.read_text()
    for rid, robot in scn.robots.items():
        line = f"# robot {rid}: clock offset {robot.clock.offset_s:g} s, drift "
        assert f"{line}{robot.clock.drift_ppm:g} ppm" in text


@pytest.mark.parametrize("name", sorted(bundled_scenarios()))
def test_the_yaml_reads_back_as_the_document_for_every_bundled_scenario(name: str) -> None:
    path = bundled_scenarios()[name]
    scn = load_scenario(path)
    source = ScenarioSource(name, "0" * 64, bundled=name)
    text = compose_yaml(scn, source, REPO / "deploy", f"synform deploy compose {name}")
    assert yaml.safe_load(text) == compose(scn, source, "..")


def test_strings_yaml_would_reinterpret_stay_strings(configs: Path) -> None:
    raw = tomllib.loads((configs / "default.toml").read_text())
    robots = raw.pop("robots")
    renamed = {"leader": "no", "f1": "1e3", "f2": "on", "f3": "007", "f4": "null"}
    raw["robots"] = {
        renamed[rid]: {**r, **({"leader": renamed[r["leader"]]} if "leader" in r else {})}
        for rid, r in robots.items()
    }
    scn: Scenario = scenario_from_dict({**raw, "name": "odd: names #1"})
    source = ScenarioSource("x.toml", "0" * 64, mount="../x.toml", overrides=("seed=3",))
    doc = yaml.safe_load(compose_yaml(scn, source, REPO / "deploy", "synform deploy compose x"))
    assert doc == compose(scn, source, "..")
    assert {s for s in doc["services"] if s.startswith("agent-")} == {
        f"agent-{r}" for r in renamed.values()
    }
    assert re.fullmatch(r"[a-z0-9][a-z0-9_-]*", doc["x-synform"]["project"])


@pytest.mark.parametrize("path", [CHECKED_IN, CHECKED_IN.with_name("compose.secure.yaml")])
def test_every_service_command_parses_with_the_real_cli(path: Path) -> None:
    """Every service's subcommand, flags and values exist in this build's CLI."""
    doc = yaml.safe_load(path.read_text())
    missing = []
    for svc in doc["services"].values():
        sub = cli.get_command(click.Context(cli), svc["command"][0])
        if sub is None:
            missing.append(svc["command"][0])
            continue
        sub.make_context(svc["command"][0], list(svc["command"][1:]))  # raises on a bad flag
    assert not missing, f"no such subcommand: synform {', '.join(sorted(set(missing)))}"


def _stages(text: str) -> dict[str, str]:
    """The Dockerfile's stages by name, each its text."""
    parts = re.split(r"^FROM ", text, flags=re.M)[1:]
    return {p.split("\n", 1)[0].split(" AS ")[-1]: p for p in parts}


def test_the_dockerfile_copies_every_package_and_builds_the_solver() -> None:
    text = (REPO / "deploy" / "Dockerfile").read_text()
    assert re.search(r"^ARG BASE=python:3\.11-slim$", text, re.M)  # the default for users
    copied = set()
    for line in re.findall(r"^COPY (?!--from)(.+)$", text, re.M):
        *sources, _ = shlex.split(line)
        for src in sources:
            assert (REPO / src).exists(), f"COPY {src}: no such file in the repository"
            copied.add(src.rstrip("/"))
    pyproject = tomllib.loads((REPO / "pyproject.toml").read_text())
    roots = {p.split(".")[0] for p in pyproject["tool"]["setuptools"]["packages"]} - {"synform"}
    dirs = set(pyproject["tool"]["setuptools"]["package-dir"].values())
    assert roots | dirs | {"synform", "pyproject.toml", pyproject["project"]["readme"]} <= copied
    assert 'ENTRYPOINT ["synform"]' in text
    allow = {
        line.removeprefix("!").rstrip("/")
        for line in (REPO / "deploy" / "Dockerfile.dockerignore").read_text().splitlines()
        if line.startswith("!")
    }
    assert copied <= allow, "the .dockerignore allowlist must let every COPY source in"


def test_the_compiler_stays_in_the_builder_and_the_solvers_are_prebuilt() -> None:
    stages = _stages((REPO / "deploy" / "Dockerfile").read_text())
    assert list(stages)[-1] == "runtime"  # the default target
    assert [n for n, body in stages.items() if "gcc" in body] == ["builder"]
    # Run from /, not the source folder (whose synform/ would shadow the install), and
    # --all fails the build unless every bundled scenario got a compiled solver.
    assert re.search(r"cd / && synform build-solver --all$", stages["builder"], re.M)
    assert "COPY --from=builder /opt/synform/solvers" in stages["runtime"]
    assert "FROM ${BASE} AS runtime-base" in (REPO / "deploy" / "Dockerfile").read_text()
    for name in ("runtime", "monitor"):
        assert "runtime-base" in stages[name].split("\n", 1)[0], name


def test_a_non_editable_install_gets_every_package() -> None:
    """The image installs with `pip install .`: a package missing from pyproject's list
    works in a developer's editable install and breaks every container."""
    pyproject = tomllib.loads((REPO / "pyproject.toml").read_text())
    listed = set(pyproject["tool"]["setuptools"]["packages"])
    renamed = {v: k for k, v in pyproject["tool"]["setuptools"]["package-dir"].items()}
    found = set()
    for init in REPO.glob("*/**/__init__.py"):
        rel = init.parent.relative_to(REPO)
        if rel.parts[0] in {"tests", "build"} or rel.parts[0].startswith("."):
            continue
        top = renamed.get(rel.parts[0])
        found.add(".".join([top, *rel.parts[1:]]) if top else ".".join(rel.parts))
    assert found == listed
