"""Packaging: one installed top-level name, ``dgenv``; the dissertation's agents installed as
``dgenv.agents_reference``; the ``train`` scripts left out (they run from a checkout)."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
tomllib = pytest.importorskip("tomllib")


def _config() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_the_package_list_is_every_package_folder():
    cfg = _config()
    folders = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "dgenv").rglob("__init__.py")}
    folders |= {"dgenv." + ".".join(p.parent.relative_to(ROOT).parts)
                for p in (ROOT / "agents_reference").rglob("__init__.py")}
    assert set(cfg["packages"]) == folders
    assert cfg["package-dir"] == {"dgenv.agents_reference": "agents_reference"}


@pytest.mark.slow
def test_the_wheel_holds_dgenv_only_with_its_data(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("dgenv", "agents_reference", "train"):
        shutil.copytree(ROOT / name, src / name, ignore=ignore)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                    str(tmp_path / "wheel"), str(src)], check=True, capture_output=True)
    (wheel,) = (tmp_path / "wheel").glob("dgenv-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names} == {"dgenv", next(n.split("/")[0] for n in names if ".dist-info/" in n)}
    assert "dgenv/agents_reference/mas.py" in names
    shipped = {p.relative_to(ROOT).as_posix() for pattern in ("dgenv/cases/data/*.json", "dgenv/data/*.pt",
                                                                "dgenv/data/headroom/*.json",
                                                                "dgenv/scenario_sets/*.json")
               for p in ROOT.glob(pattern)}
    assert shipped and shipped <= set(names)
