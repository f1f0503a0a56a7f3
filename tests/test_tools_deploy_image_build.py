"""deploy/image_build.py, the Dockerfile's helper: the dependency lists it installs in a
layer of their own, and the duplicate shared libraries it turns into links."""

from __future__ import annotations

import importlib.util
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("image_build", REPO / "deploy" / "image_build.py")
assert _spec is not None and _spec.loader is not None
image_build = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(image_build)


def test_the_requirements_are_pyprojects_and_the_runtime_needs_no_rerun() -> None:
    pyproject = REPO / "pyproject.toml"
    project = tomllib.loads(pyproject.read_text())["project"]
    runtime = image_build.requirements(pyproject, None)
    assert runtime == project["dependencies"]
    assert not any(r.startswith(("rerun", "matplotlib")) for r in runtime)
    assert any(r.startswith("rerun-sdk") for r in image_build.requirements(pyproject, "monitor"))


def test_identical_libraries_in_a_folder_become_links_to_one_copy(tmp_path: Path) -> None:
    lib = tmp_path / "pkg"
    lib.mkdir()
    for name in ("libx.so", "libx.so.3", "libx.so.3.7"):
        (lib / name).write_bytes(b"x" * 1000)
    (lib / "liby.so").write_bytes(b"y" * 1000)  # same size, other bytes: kept
    (tmp_path / "libx.so").write_bytes(b"x" * 1000)  # another folder: kept
    assert image_build.link_duplicates(tmp_path) == 2000
    assert not (lib / "libx.so.3.7").is_symlink()
    for name in ("libx.so", "libx.so.3"):
        assert (lib / name).is_symlink() and (lib / name).readlink() == Path("libx.so.3.7")
        assert (lib / name).read_bytes() == b"x" * 1000
    assert not (lib / "liby.so").is_symlink() and not (tmp_path / "libx.so").is_symlink()
    assert image_build.link_duplicates(tmp_path) == 0  # idempotent
