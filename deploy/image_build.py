"""Helpers for deploy/Dockerfile's build stages (the standard library only: they run
before synform is installed).

``requirements PYPROJECT [EXTRA]``: the project's dependencies (or one extra's), one per
line, so they install in a layer of their own that survives edits of the source.
``link-duplicates DIR``: wheels cannot hold symlinks, so a library shipped as
``libx.so``, ``libx.so.3`` and ``libx.so.3.7`` is three identical files; keep the one
with the longest name and make the others symlinks to it.
"""

from __future__ import annotations

import hashlib
import sys
import tomllib
from collections import defaultdict
from pathlib import Path


def requirements(pyproject: Path, extra: str | None) -> list[str]:
    project = tomllib.loads(pyproject.read_text())["project"]
    if extra is None:
        return list(project["dependencies"])
    return list(project["optional-dependencies"][extra])


def link_duplicates(root: Path) -> int:
    """Bytes saved by linking identical shared libraries within each folder under ``root``."""
    saved = 0
    for folder in sorted({p.parent for p in root.rglob("*.so*")}):
        groups: dict[tuple[int, str], list[Path]] = defaultdict(list)
        for lib in folder.glob("*.so*"):
            if lib.is_file() and not lib.is_symlink():
                digest = hashlib.sha256(lib.read_bytes()).hexdigest()
                groups[(lib.stat().st_size, digest)].append(lib)
        for (size, _), libs in groups.items():
            keep = max(libs, key=lambda p: (len(p.name), p.name))
            for lib in libs:
                if lib != keep:
                    lib.unlink()
                    lib.symlink_to(keep.name)
                    saved += size
    return saved


def main(argv: list[str]) -> None:
    match argv:
        case ["requirements", pyproject, *extra] if len(extra) <= 1:
            print(*requirements(Path(pyproject), extra[0] if extra else None), sep="\n")
        case ["link-duplicates", root]:
            print(f"{link_duplicates(Path(root)) / 1e6:.0f} MB of duplicate libraries linked")
        case _:
            sys.exit(
                f"usage: {Path(__file__).name} requirements PYPROJECT [EXTRA] | link-duplicates DIR"
            )


if __name__ == "__main__":
    main(sys.argv[1:])
