"""The study's robustness and truth tables from run folders made here (no engine run)."""

from __future__ import annotations

import json

import numpy as np

from scara_study import robustness, study_truth
from scara_control.metrics import iteration_errors, read_summary, write_summary


def _its(rms_scale: list[float], cont_deg: float = 2e-5) -> list:
    """Iterations whose true sampled error is rms_scale[k] (deg, every joint) and whose
    continuous error is cont_deg at one dense point."""
    out = []
    for k, a in enumerate(rms_scale, 1):
        e = np.full((3, 4), np.radians(a))
        cont = np.zeros((2 * 4 + 1, 4))
        cont[::4] = e
        cont[1] = np.radians(cont_deg)
        out.append(iteration_errors(k, e, 0 * e, e, cont, 4))
    return out


def _run(folder, rms_scale, events=(), cont_deg=2e-5) -> None:  # noqa: ANN001
    write_summary(folder, "noilc", "batch", 1e-3, 3, {}, _its(rms_scale, cont_deg),
                  {"learning_events": list(events)})


def test_robustness_outcome_rose_and_failures(tmp_path):
    _run(tmp_path / "flat", [1.0, 0.1, 0.105])
    _run(tmp_path / "rose", [1.0, 0.1, 0.2])
    _run(tmp_path / "stopped", [1.0, 0.1, 0.2],
         [{"iteration": 3, "action": "stop_learning", "reason": "r"}])
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "failed.json").write_text(json.dumps({"ok": False,
                                                             "reason": "ValueError: boom"}))
    flat, rose = robustness.outcome(tmp_path / "flat"), robustness.outcome(tmp_path / "rose")
    assert not flat.rose and rose.rose  # 1.05x is no rise, 2x is
    assert np.allclose([flat.first, flat.final, flat.final_cont], [1.0, 0.105, 0.105])
    assert robustness.outcome(tmp_path / "stopped").stopped == "stop_learning (iteration 3)"
    assert robustness.outcome(tmp_path / "bad") == "ValueError: boom"
    assert robustness.outcome(tmp_path / "none").startswith("not run")


def test_truth_fields_verdicts(tmp_path):
    """noilc's continuous target (2e-5 and 1.3x the floor), the sensor target (2 counts)
    and the robustness verdict, each once met and once missed."""
    floor = {"points": 4, "worst_deg": [1e-5] * 4, "rms_deg": [1e-6] * 4,
             "sampled_worst_deg": [3e-6] * 4}
    (tmp_path / "hold_floor.json").write_text(json.dumps(floor))
    counts = 8388608
    count = 360.0 / counts
    for case in robustness.cases():
        _run(tmp_path / "robust" / case.key / "noilc", [1.0, 0.1, 0.1])

    def fields(cont: float, noise: float) -> dict:  # the last sampled error: 1e-7 deg
        _run(tmp_path / "noilc", [1.0, 1e-7], cont_deg=cont)
        _run(tmp_path / "noilc_noise", [1.0, 1e-7], cont_deg=noise)
        s = {k: read_summary(tmp_path / k) for k in ("noilc", "noilc_noise")}
        return study_truth.fields(tmp_path, s, lambda ok: "met" if ok else "missed", counts)

    good = fields(1.2e-5, 1.5 * count)
    assert good["noilc_cont_ok"] == "met" and good["noilc_noise_true_ok"] == "met"
    assert good["robust_ok"] == "met" and good["noilc_floor_ratio"] == "1.20-1.20"
    bad = fields(1.4e-5, 2.5 * count)  # 1.4x the floor (under 2e-5), 2.5 counts
    assert bad["noilc_cont_ok"] == "missed" and bad["noilc_noise_true_ok"] == "missed"
    _run(tmp_path / "robust" / "payload" / "noilc", [1.0, 0.1, 0.3])
    assert fields(1.2e-5, count)["robust_ok"] == "missed"


def test_engine_section_rows(tmp_path):
    doc = {"open_loop": {"motion_deg": 44.0, "rows": [
        {"variant": "RK4", "friction": "off", "max_dev_deg": 7.0e-6, "cause": "soft"}]}}
    (tmp_path / "m.json").write_text(json.dumps(doc))
    text = study_truth.engine_section(tmp_path / "m.json")
    assert "| RK4 | off | 7.00e-06 | soft |" in text and "44 deg" in text
    assert study_truth.engine_section(tmp_path / "none.json").startswith("Not run here")
