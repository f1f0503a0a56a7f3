"""Resolving a scenario's plugins: one mechanism for every pluggable part.

A plugin is named either ``"module:attr"`` (imported, with the scenario's ``plugin_paths``
ahead on ``sys.path``) or by the name an installed distribution registers in the part's
entry-point group (``synform.controllers``, ``synform.estimators``, ``synform.world_models``).
The scenario resolves its plugins once, when it is validated, and every failure is a
one-line error naming the field: a module that does not import, a missing attribute, an
object that lacks a member of its protocol, an unknown name. Imports are this module's
business (the pure core never imports by name).
"""

from __future__ import annotations

import functools
import importlib
import importlib.metadata as md
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from synform.agents.plugin_contract import (
    CONTROLLER_MEMBERS,
    ESTIMATOR_MEMBERS,
    ESTIMATOR_METHODS,
    missing_members,
)
from synform.sim_world.world_models import WORLD_MODEL_MEMBERS


@dataclass(frozen=True)
class Kind:
    """One pluggable part: its entry-point group and the members its protocol needs."""

    noun: str  # "controller", as an error names it
    group: str  # entry-point group
    methods: tuple[str, ...]  # a class must have these
    members: tuple[str, ...]  # what it builds must have these


CONTROLLERS = Kind("controller", "synform.controllers", CONTROLLER_MEMBERS, CONTROLLER_MEMBERS)
ESTIMATORS = Kind("leader estimator", "synform.estimators", ESTIMATOR_METHODS, ESTIMATOR_MEMBERS)
WORLD_MODELS = Kind("world model", "synform.world_models", WORLD_MODEL_MEMBERS, WORLD_MODEL_MEMBERS)


@dataclass(frozen=True)
class Plugin:
    """A resolved plugin: the factory and where it came from (for reports)."""

    field: str  # the scenario field that names it, e.g. robots.f1.controller
    name: str  # as written there
    factory: Any  # called with the part's setup and its params
    module: str  # the module it was found in
    distribution: str | None  # the installed distribution that provides it, if any
    version: str | None

    def report(self) -> dict[str, str | None]:
        """The entry of the metrics JSON's ``plugins``."""
        return {
            "field": self.field,
            "name": self.name,
            "module": self.module,
            "distribution": self.distribution,
            "version": self.version,
        }


def add_paths(paths: Sequence[str]) -> None:
    """Put ``paths`` (absolute) ahead on ``sys.path``, once each, so plugins import."""
    for p in reversed(paths):
        if p not in sys.path:
            sys.path.insert(0, p)


def resolve(name: str, kind: Kind, field: str, builtins: Sequence[str] = ()) -> Plugin:
    """``name`` (``module:attr`` or an entry point of ``kind.group``) resolved, checked
    against ``kind``'s protocol; a ValueError (one line, naming ``field``) otherwise."""
    if ":" in name:
        mod_name, _, attr = name.partition(":")
        try:
            module = importlib.import_module(mod_name)
        except Exception as exc:  # whatever a user's module raises while importing
            raise ValueError(
                f"{field}: {name!r}: module {mod_name!r} does not import ({why(exc)})"
            ) from None
        obj: Any = module
        for part in attr.split("."):
            if not hasattr(obj, part):
                raise ValueError(
                    f"{field}: {name!r}: module {mod_name!r} has no attribute {attr!r}"
                )
            obj = getattr(obj, part)
        dist = _distribution(mod_name)
    else:
        eps = md.entry_points(group=kind.group, name=name)
        if not eps:
            known = sorted(ep.name for ep in md.entry_points(group=kind.group))
            raise ValueError(
                f"{field}: unknown {kind.noun} {name!r} (built-in: {', '.join(builtins)}; or "
                f"'module:attr', or an entry point of {kind.group}: "
                f"{', '.join(known) or 'none installed'})"
            )
        ep = next(iter(eps))
        try:
            obj = ep.load()
        except Exception as exc:  # whatever a user's module raises while importing
            raise ValueError(
                f"{field}: {name!r}: entry point {ep.value!r} does not load ({why(exc)})"
            ) from None
        mod_name = ep.module
        dist = (ep.dist.name, ep.dist.version) if ep.dist is not None else _distribution(mod_name)
    if not callable(obj):
        raise ValueError(f"{field}: {name!r} is not callable (a class or factory is needed)")
    missing = missing_members(obj, kind.methods) if isinstance(obj, type) else []
    if missing:
        raise ValueError(f"{field}: {name!r} is not a {kind.noun}: it lacks {', '.join(missing)}")
    return Plugin(field, name, obj, mod_name, *(dist or (None, None)))


def check_instance(obj: object, plugin: Plugin, kind: Kind) -> None:
    """What a factory built must satisfy the protocol (a factory function is checked here)."""
    missing = missing_members(obj, kind.members)
    if missing:
        raise ValueError(
            f"{plugin.field}: {plugin.name!r} built a {type(obj).__name__}, which is not a "
            f"{kind.noun}: it lacks {', '.join(missing)}"
        )


@functools.cache
def _distribution(mod_name: str) -> tuple[str, str] | None:
    """The installed distribution providing top-level package of ``mod_name``, if any."""
    names = md.packages_distributions().get(mod_name.split(".")[0], [])
    if not names:
        return None
    return names[0], md.version(names[0])


def why(exc: BaseException) -> str:
    """``exc`` in one line: its type and the first line of its message."""
    return f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}".rstrip(": ")


def absolute_paths(paths: Sequence[str], base_dir: Path | None) -> tuple[str, ...]:
    """``plugin_paths`` relative to the scenario's folder, made absolute (the served
    scenario then names the same folders for every process on this machine)."""
    base = Path(base_dir or ".")
    return tuple(str((base / p).resolve()) for p in paths)
