"""A law from another package (examples/p_ilc_law, installed into a temporary folder with
pip, found through its entry point) runs by name in the batch engine, the four-process
cell, the single-process cell and a sweep, with the same per-iteration errors; an unknown
name and a broken plug-in fail with clear messages."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ros_helpers import REPO, new_domain, ros_env

pytestmark = pytest.mark.timeout(300)
ITER = 3
SETS = ("--set", "path.duration=0.25")  # 251 samples
KEYS = ("e_max_deg", "e_rms_deg", "e_ave_deg", "e_true_max_deg", "e_cont_max_deg")


def _install(src: Path, tmp: Path) -> Path:
    """pip install --target of a copy of `src` (no build files in the tree): the folder."""
    copy, site = tmp / "src", tmp / "site"
    shutil.copytree(src, copy, ignore=shutil.ignore_patterns("build", "*.egg-info",
                                                             "__pycache__"))
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                    "--no-build-isolation", "--target", str(site), str(copy)], check=True,
                   capture_output=True)
    return site


def _with(site: Path, env: dict[str, str] | None = None) -> dict[str, str]:
    env = dict(os.environ if env is None else env)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(site), env.get("PYTHONPATH")]))
    env.setdefault("MPLBACKEND", "Agg")
    return env


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    return _install(REPO / "examples" / "p_ilc_law", tmp_path_factory.mktemp("p_ilc"))


def _errors(summary: Path) -> list[dict[str, list[float]]]:
    doc = json.loads(summary.read_text())
    assert doc["controller"] == "p_ilc" and len(doc["iterations"]) == ITER
    return [{k: it[k] for k in KEYS} for it in doc["iterations"]]


def _run(cmd: list[str], env: dict[str, str], timeout: float = 180) -> str:
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout,
                         cwd=REPO)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-3000:]
    return res.stdout


def test_p_ilc_by_name_in_engine_cells_and_sweep(site, tmp_path):
    py = sys.executable
    _run([py, "-m", "scara_control.engine", "--controller", "p_ilc", "--iterations",
          str(ITER), "--out", str(tmp_path / "batch"), *SETS], _with(site))
    batch = _errors(tmp_path / "batch" / "summary.json")
    doc = json.loads((tmp_path / "batch" / "summary.json").read_text())
    assert doc["scenario"]["law_config"] == {"p_ilc": {"shift": 1, "gamma_p": [6100.0] * 4}}
    # the law learns: the sampled error falls at every iteration (P-type, Gamma_p > 0)
    e = [max(it["e_max_deg"]) for it in batch]
    assert e[1] < 0.85 * e[0] and e[2] < 0.85 * e[1], e
    domain = new_domain()
    runs = {}
    for label, extra in (("cell", ()), ("single", ("--single-process",))):
        out = tmp_path / label
        _run([str(REPO / "scripts" / "run_experiment.sh"), "--controller", "p_ilc",
              "--iterations", str(ITER), "--out", str(out), *SETS, *extra],
             _with(site, ros_env(domain, ros2=True)))
        runs[label] = _errors(out / "summary.json")
    spec = tmp_path / "spec.yaml"
    spec.write_text(f"laws: [p_ilc]\niterations: {ITER}\nset:\n  path.duration: 0.25\n")
    _run([str(REPO / "scripts" / "sweep.sh"), str(spec), "--out", str(tmp_path / "sw"),
          "--workers", "0", "--no-progress"], _with(site))
    (point,) = (tmp_path / "sw" / "points").iterdir()
    runs["sweep"] = _errors(point / "summary.json")
    # lockstep: the same plant steps from the same commands, so every error is bit for bit
    # the batch engine's (measured: max difference 0.0 for each key and iteration)
    assert runs["sweep"] == batch and runs["cell"] == batch and runs["single"] == batch


def test_unknown_law_lists_the_installed_ones(site):
    res = subprocess.run([sys.executable, "-m", "scara_control.engine", "--controller",
                          "no_such_law", "--iterations", "1", "--out", "/nonexistent"],
                         env=_with(site), capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert "error: unknown controller 'no_such_law'; installed laws: d_ilc, " in res.stderr
    assert ", p_ilc, " in res.stderr and "fuzzy_adaptive_ilc" in res.stderr, res.stderr


def test_broken_plug_in_is_named_with_its_distribution(tmp_path):
    pkg = tmp_path / "broken"
    pkg.mkdir()
    (pkg / "pyproject.toml").write_text(
        '[build-system]\nrequires = ["setuptools>=61"]\nbuild-backend = '
        '"setuptools.build_meta"\n[project]\nname = "scara-broken-law"\nversion = "0.1"\n'
        '[project.entry-points."scara.laws"]\nbroken = "broken_law:SPEC"\n'
        '[tool.setuptools]\npy-modules = ["broken_law"]\n')
    (pkg / "broken_law.py").write_text('raise RuntimeError("boom at import")\n')
    site = _install(pkg, tmp_path / "inst")
    code = ("import sys\nfrom scara_control.laws import get_law, law_names\n"
            "print(','.join(law_names()))\n"
            "try:\n    get_law('broken')\nexcept TypeError as exc:\n    print(exc)\n")
    out = _run([sys.executable, "-c", code], _with(site)).splitlines()
    assert "broken" in out[0].split(",") and "pd_ilc" in out[0].split(",")
    assert out[1] == ("law 'broken' (entry point 'broken_law:SPEC' of distribution "
                      "'scara-broken-law') failed to load: RuntimeError: boom at import")
    res = subprocess.run([sys.executable, "-m", "scara_control.engine", "--controller",
                          "broken", "--iterations", "1", "--out", str(tmp_path / "o")],
                         env=_with(site), capture_output=True, text=True, timeout=60)
    assert res.returncode != 0 and "law 'broken' (entry point 'broken_law:SPEC' of " \
        "distribution 'scara-broken-law') failed to load" in res.stderr, res.stderr


def test_the_example_packages_own_tests_pass_installed(site):
    """examples/p_ilc_law/tests against the installed package (its registration too)."""
    out = _run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rs",
                str(REPO / "examples" / "p_ilc_law" / "tests")], _with(site))
    assert "4 passed" in out and "skipped" not in out, out


def test_same_law_twice_is_one_two_targets_an_error(monkeypatch):
    """The registry's view of entry points (importlib.metadata's EntryPoint objects): a
    law seen twice with the same target (the venv's install and colcon's egg-info) is one;
    the same name with two targets names both."""
    from importlib.metadata import EntryPoint

    from scara_control import laws
    from scara_control.law_api import LawPluginError

    group = "scara.laws"
    pd = EntryPoint("pd_ilc", "scara_control.laws.pd_ilc:SPEC", group)
    monkeypatch.setattr(laws, "entry_points", lambda group: [pd, pd])
    laws.refresh()
    try:
        assert laws.law_names() == ("pd_ilc",)
        assert laws.get_law("pd_ilc").name == "pd_ilc"
        other = EntryPoint("pd_ilc", "elsewhere:SPEC", group)
        monkeypatch.setattr(laws, "entry_points", lambda group: [pd, other])
        laws.refresh()
        with pytest.raises(LawPluginError, match=r"^law 'pd_ilc' is registered twice with "
                           r"different targets: 'scara_control.laws.pd_ilc:SPEC' \("
                           r"distribution '\?'\) and 'elsewhere:SPEC' \(distribution '\?'\)$"):
            laws.law_names()
        wrong = EntryPoint("p_x", "scara_control.laws.pd_ilc:SPEC", group)
        monkeypatch.setattr(laws, "entry_points", lambda group: [wrong])
        laws.refresh()
        with pytest.raises(LawPluginError, match=r"^law 'p_x' \(entry point 'scara_control"
                           r"\.laws\.pd_ilc:SPEC' of distribution '\?'\) is registered "
                           r"under another name: its LawSpec says 'pd_ilc'$"):
            laws.get_law("p_x")
    finally:
        monkeypatch.undo()
        laws.refresh()
