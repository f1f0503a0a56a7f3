"""A copy of the repository laid out as the installed package: ``synform/`` with the
package-dir folders (agents/, network_emulator/, sim_world/, configs/) moved under it.

Tools that read a package from its folder (grimp for the import contracts, mutmut for
mutant names) need it: the source tree keeps those folders at the top level."""

from __future__ import annotations

import shutil
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def installed_layout(dest: Path) -> Path:
    ignore = shutil.ignore_patterns("__pycache__")
    shutil.copytree(REPO / "synform", dest / "synform", ignore=ignore)
    package_dir = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-dir"
    ]
    for name, folder in package_dir.items():
        target = dest.joinpath(*name.split("."))
        assert not target.exists(), f"{name} is both a folder of synform/ and a package-dir"
        shutil.copytree(REPO / folder, target, ignore=ignore)
    return dest
