""".ci/constraints.txt and its checker (.ci/check_constraints.py), on this environment's
real installed metadata: the file pins every package the project needs (torch at the CPU
wheel's 2.13.0, no CUDA package), and the checker finds a wrong or a missing pin."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONSTRAINTS = ROOT / ".ci" / "constraints.txt"


def _checker():
    spec = importlib.util.spec_from_file_location("check_constraints",
                                                  ROOT / ".ci" / "check_constraints.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


cc = _checker()


def _needed() -> dict[str, set[str]]:
    """What this environment's installed project needs (with the test extra), and the
    trees of Ray and of the lerobot extra's packages where they are installed (the ray and
    lerobot extras of an older install may be missing)."""
    need = cc.closure(cc.ROOT, {"test"}, cc._version_of, cc._requires_of)
    for dist in ("ray", "pyarrow", "av", "rerun-sdk"):
        if cc._version_of(dist) is not None:
            need.update(cc.closure(dist, set(), cc._version_of, cc._requires_of))
    need.pop(cc.canonical(cc.ROOT), None)
    return need


def test_the_committed_file_pins_what_the_project_needs():
    pins = cc.read_pins(CONSTRAINTS.read_text())
    assert pins["torch"] == "2.13.0"  # the CPU wheel, no local label: never a CUDA build
    assert not [n for n in pins if n.startswith(("nvidia-", "cuda-", "triton"))]
    assert {"ray", "pytest", "h5py", "textual", "pygame", "numpy", "pyarrow", "av",
            "rerun-sdk"} <= set(pins)
    missing = sorted(set(_needed()) - set(pins))
    assert not missing, f"needed but not pinned: {missing} (run .ci/lock)"


def test_the_checker_passes_this_environment_pinned_as_it_is():
    need = _needed()
    pins = {n: cc._version_of(n) for n in need}
    assert cc.problems(pins, need, cc._version_of) == []


def test_the_checker_names_a_wrong_version_and_a_missing_pin():
    need = _needed()
    pins = {n: cc._version_of(n) for n in need}
    pins["h5py"] = "0.0.1"
    del pins["numpy"]
    bad = cc.problems(pins, need, cc._version_of)
    assert len(bad) == 2, bad
    assert bad[0].startswith("h5py: ") and "pins ==0.0.1" in bad[0]
    assert bad[1].startswith("numpy: needed but not pinned")


def test_a_local_label_satisfies_its_pin():
    pins = {"torch": "2.13.0"}
    assert cc.problems(pins, {"torch": set()}, lambda n: "2.13.0+cpu") == []
    assert cc.problems(pins, {"torch": set()}, lambda n: "2.12.0+cpu")


def test_the_command_is_one_line_per_problem_and_exit_1(tmp_path):
    text = CONSTRAINTS.read_text()
    have = cc._version_of("h5py")
    wrong = tmp_path / "constraints.txt"
    wrong.write_text(text.replace(f"h5py=={cc.read_pins(text)['h5py']}", "h5py==0.0.1"))
    p = subprocess.run([sys.executable, str(ROOT / ".ci" / "check_constraints.py"),
                        str(wrong), "--extras", "test"], capture_output=True, text=True, check=False,
                       timeout=60)
    assert p.returncode == 1, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if "h5py" in ln]
    want = f"check_constraints: h5py: {have} installed, the constraints file pins ==0.0.1"
    assert lines == [want], p.stderr
