"""Mutation testing of the delay core and the metrics: ``mutmut run``, one process.

mutmut names a mutant by its file's path, and the core's files install as ``synform.*``
from top-level folders, so it runs on a copy laid out as installed, with this pyproject's
``[tool.mutmut]`` (what to mutate, the pure tests to run) and these tests::

    .venv/bin/python tests/mutation_run.py /tmp/mutation   # then, there: mutmut results
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from installed_layout import REPO, installed_layout


def main(dest: Path) -> int:
    root = installed_layout(dest)
    shutil.copytree(REPO / "configs", root / "configs")  # the tests' ``configs`` fixture
    shutil.copytree(REPO / "tests", root / "tests", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", root / "pyproject.toml")
    mutmut = Path(sys.executable).with_name("mutmut")
    return subprocess.run([str(mutmut), "run", "--max-children", "1"], cwd=root).returncode


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
