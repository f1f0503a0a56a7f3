"""Key lists the docs declare (machine-readable blocks) and the keys data actually carries,
for the tests that keep docs/scenario.md and docs/metrics.md complete in both directions.

A doc declares its keys in a fenced block opened with ```keys: one dotted path a line,
``<...>`` for a map's free keys (robot ids, link names, counters) and ``[]`` for a list's
items; text after two spaces is a comment. Add a key to the block when you add it to the
data, and the tests pass again.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

DOCS = Path(__file__).resolve().parents[1] / "docs"


def declared(doc: str, block: str = "keys") -> dict[str, str]:
    """path -> comment, from every ```<block> fenced block of docs/<doc>."""
    text = (DOCS / doc).read_text()
    out = {}
    for body in re.findall(rf"^```{block}\n(.*?)^```", text, re.M | re.S):
        for line in body.splitlines():
            path, _, note = line.strip().partition("  ")
            if path:
                out[path] = note.strip()
    return out


def data_paths(
    obj: Any, free: set[str], named: set[str] = frozenset(), prefix: str = ""
) -> set[str]:
    """Every dotted path in ``obj``. A map whose path is in ``free`` has free keys, written
    ``<*>``, except those whose path is in ``named`` (``runtime.world`` beside
    ``runtime.<process>``): a path takes the named form where the docs have one."""
    out: set[str] = set()
    if isinstance(obj, dict):
        for k, v in obj.items():
            p = f"{prefix}.{k}" if prefix else str(k)
            if prefix in free and p not in named:
                p = f"{prefix}.<*>"
            out.add(p)
            out |= data_paths(v, free, named, p)
    elif isinstance(obj, list):
        p = f"{prefix}.[]"
        for v in obj:  # a list of scalars has no keys below it
            if isinstance(v, dict | list):
                out.add(p)
                out |= data_paths(v, free, named, p)
    return out


def normalise(paths: set[str] | dict[str, str]) -> set[str]:
    """Any ``<name>`` placeholder becomes ``<*>``."""
    return {re.sub(r"<[^>]*>", "<*>", p) for p in paths}


def prefixes(paths: set[str] | dict[str, str]) -> set[str]:
    """Every path and every leading part of one."""
    out = set()
    for p in paths:
        parts = p.split(".")
        out |= {".".join(parts[: i + 1]) for i in range(len(parts))}
    return out


def free_maps(paths: set[str]) -> set[str]:
    """The map paths whose children are placeholders."""
    return {p.rsplit(".", 1)[0] for p in paths if p.endswith("<*>") and "." in p} | (
        {""} if "<*>" in paths else set()
    )


def metrics_keys(shell: str) -> tuple[set[str], set[str]]:
    """(every documented metrics path, those every run of ``shell`` must emit)."""
    docs = declared("metrics.md")
    allowed = prefixes(normalise(docs))
    must = normalise({p for p, note in docs.items() if _required_in(note, shell)})
    return allowed, must


def _required_in(note: str, shell: str) -> bool:
    """A key's comment says when it appears: ``[up]``, ``[sim]``, ``[when …]`` (not always)."""
    if note.startswith("[when"):
        return False
    if note.startswith("[up]"):
        return shell == "up"
    return not note.startswith("[chaos]")


def check_metrics_keys(metrics: dict, shell: str) -> None:
    allowed, must = metrics_keys(shell)
    named = {p for p in prefixes(declared("metrics.md")) if "<" not in p}
    emitted = data_paths(metrics, free_maps(allowed), named)
    assert emitted <= allowed, f"metrics keys missing from docs/metrics.md: {emitted - allowed}"
    assert must <= emitted, f"documented metrics keys a {shell} run did not emit: {must - emitted}"
