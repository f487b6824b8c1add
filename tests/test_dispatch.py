"""The device dispatch generated from the model registry (``dgenv/sim/dispatch.py``) and the
simulator core that names no model."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from dgenv.sim import dispatch, layout as L
from dgenv.sim.models import (
    REGISTRY,
    by_family,
    controlled_machines,
    kernel_module,
    slot_layout,
    slot_states,
    state_count,
)

ROOT = Path(__file__).resolve().parents[1]
MODEL_NAMES = ("SEXS", "EXST1", "IEEEST", "GAST", "ROWEN", "GENROU", "GENCLS", "SOFC", "Motor3", "LFPI", "RGOV",
               "TGOV1")


def test_core_files_name_no_model():
    files = [p for p in (ROOT / "dgenv" / "sim").glob("*.py")]
    files += [ROOT / "dgenv" / "smallsignal.py", ROOT / "dgenv" / "cases" / "loader.py",
              ROOT / "dgenv" / "cases" / "andes_export.py"]
    for path in files:
        text = path.read_text()
        for name in MODEL_NAMES[:6]:
            assert f'"{name}"' not in text, f"{path.name} names {name}"


def test_kernel_imports_no_model_module():
    text = (ROOT / "dgenv" / "sim" / "kernel.py").read_text()
    assert not re.search(r"from \.models import (?!loads)", text)
    assert "from .models.loads import" in text           # the ZIP load equations, not a device model


def test_source_dispatches_every_typed_model_by_its_code():
    text = dispatch.source()
    body = text.split("def derivatives(")[1].split("\n\n\n")[0]
    for family in ("exc", "gov"):
        for name in by_family(family):
            spec = REGISTRY[name]
            if spec.typed:
                assert f"code == {spec.code}:" in body, name
                assert f"_{name.lower()}.derivatives(" in body, name
    for name in by_family("mach"):                      # the last kernel is the branch of last resort
        kernel = kernel_module(name).__name__.rsplit(".", 1)[-1]
        assert f"_{kernel}.derivatives(" in body, name
    compile(text, "device_dispatch.py", "exec")


def test_slot_layout_is_sized_from_the_declarations():
    lay = slot_layout()
    assert lay["BLOCK_LENGTH"]["exc"] == max(state_count(n) for n in by_family("exc"))
    assert lay["BLOCK_LENGTH"]["gov"] == max(state_count(n) for n in by_family("gov"))
    assert state_count("ROWEN") == 5                     # its own four states and its controller's
    assert lay["X_PSS"] == lay["X_EXC"] + lay["BLOCK_LENGTH"]["exc"]
    assert lay["NSTATE"] >= max(state_count(n) for n in by_family("mach") if n not in controlled_machines())
    assert (L.X_EXC, L.X_PSS, L.X_GOV, L.NSTATE) == (lay["X_EXC"], lay["X_PSS"], lay["X_GOV"], lay["NSTATE"])
    assert slot_states("TGOV1") == {L.X_GOV: "lag", L.X_GOV + 1: "ll"}
    assert len(L.STATE_NAMES) == L.NSTATE


def test_unknown_layout_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="NO_SUCH"):
        L.NO_SUCH
    with pytest.raises(AttributeError):
        L.EXC_NOT_A_MODEL


@pytest.mark.slow
def test_unwritable_cache_directory_falls_back(tmp_path):
    """A cache directory that cannot be created: the dispatch is written to a private temporary
    directory and the simulator still runs."""
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    code = ("from dgenv.sim.engine import Simulator; from dgenv.cases import load_case; "
            "from dgenv.sim import dispatch; print(dispatch.compiled.__file__); "
            "s = Simulator(load_case('wscc9'), record='none'); s.advance(0.1); print(int(s.status[0]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=600,
                         env={"NUMBA_CACHE_DIR": str(blocker / "cache"), "PATH": "/usr/bin:/bin",
                              "HOME": str(tmp_path), "PYTHONPATH": str(ROOT)})
    assert out.returncode == 0, out.stderr[-2000:]
    path, status = out.stdout.split()[-2:]
    assert "dgenv-generated-" in path and status == "0"
