"""The paper's study (Section 4), regenerated: runs, figures and docs/results.md.

    python -m scara_study.study [--iterations 15] [--runs DIR] [--docs docs]

Every number on the results page comes from the run folders written here (summary.json,
errors.csv); the paper's numbers are quoted beside them for comparison only. The page's
text is templates/results.md.in (package data); `page_fields` fills it.
Size: the experiment list, the figures and the page's fields belong to one study.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from importlib import resources
from dataclasses import dataclass
from pathlib import Path
from string import Template
from typing import Any, Sequence

import numpy as np

from scara_control import engine
from scara_study import study_truth
from scara_control.config import load_experiment
from scara_control.metrics import IterationErrors, read_errors, read_summary, reduction
from scara_control.stability import spectral_radius

PAPER_FIRST_REDUCTION = (0.565, 0.458, 0.464, 0.398)
PAPER_TABLE4 = {"e_max": (4.0e-5, 2.5e-5, 7.0e-5, 6.4e-5), "e_ave": (6.4e-6, 3.2e-6, 7.4e-6,
                8.4e-6), "e_rms": (1.1e-5, 5.7e-5, 1.6e-5, 1.6e-5)}
PAPER_FIG13 = {"d_ilc": (0.87, 1.9e-4), "pd_ilc": (0.61, 1.5e-4),
               "fuzzy_adaptive_ilc": (0.028, 0.7e-4)}
TARGET_FINAL_MAX = 0.7e-4  # deg
BOTH_DIST = {"disturbance.periodic.enabled": True, "disturbance.non_periodic.enabled": True}
NOISE = {"sensor.noise_enabled": True, "sensor.quantization_enabled": True}
TARGET_NOILC = 2e-6  # deg, at the samples (issue 18; the continuous target: study_truth)
PAPER_REF34 = "cited by the paper from its ref. [34]"


@dataclass(frozen=True)
class Experiment:
    key: str
    title: str
    overrides: dict[str, Any]
    iterations: int | None = None  # None: the study's count


EXPERIMENTS = (
    Experiment("fuzzy_adaptive", "fuzzy adaptive ILC (default)", {}),
    Experiment("fuzzy_adaptive_dist", "fuzzy adaptive ILC, both paper disturbances", BOTH_DIST),
    Experiment("d_ilc", "D-type ILC", {"controller.name": "d_ilc"}),
    Experiment("pd_ilc", "PD-type ILC", {"controller.name": "pd_ilc"}),
    Experiment("ocl_pd_ilc", "open-closed-loop PD-ILC (Eq. 6-7)",
               {"controller.name": "ocl_pd_ilc"}),
    Experiment("noilc", "norm-optimal ILC (model-based, beyond the paper)",
               {"controller.name": "noilc"}),
    Experiment("noilc_dist", "norm-optimal ILC, both paper disturbances",
               {"controller.name": "noilc", **BOTH_DIST}),
    Experiment("noilc_noise", "norm-optimal ILC, noise + quantisation",
               {"controller.name": "noilc", **NOISE}),
    Experiment("d_ilc_no_ff", "D-type ILC without feedforward (paper-like Figure 13)",
               {"controller.name": "d_ilc", "controller.feedforward": False}),
    Experiment("pd_ilc_no_ff", "PD-type ILC without feedforward (paper-like Figure 13)",
               {"controller.name": "pd_ilc", "controller.feedforward": False}),
    Experiment("feedforward_pd", "torque feedforward PD (Figure 8), no learning",
               {"controller.name": "feedforward_pd"}, 2),
    Experiment("ablation_no_fuzzy", "ablation: fuzzy off",
               {"fuzzy_adaptive_ilc.fuzzy_enabled": False}),
    Experiment("ablation_no_adaptive", "ablation: adaptive term off",
               {"fuzzy_adaptive_ilc.adaptive.enabled": False}),
    Experiment("ablation_no_robust", "ablation: robust term off",
               {"fuzzy_adaptive_ilc.robust.enabled": False}),
    Experiment("non_repeating", "fuzzy adaptive ILC, random phase + noise + quantisation",
               {"disturbance.random_phase.enabled": True, **NOISE}),
)


def run_all(runs_dir: Path, iterations: int, only: Sequence[str] | None = None
            ) -> dict[str, float]:
    """Run the experiments into runs_dir/<key>; returns wall seconds per experiment."""
    from scara_sim.params import load_robot_params
    from scara_sim.plant import load_plant_config, make_plant

    cfg0 = load_experiment(iterations=1)
    plant = make_plant(load_plant_config(cfg0.files.plant), load_robot_params(cfg0.files.robot))
    reference = None
    seconds: dict[str, float] = {}
    for ex in EXPERIMENTS:
        if only and ex.key not in only:
            continue
        n_it = ex.iterations or iterations
        cfg = load_experiment(iterations=n_it, overrides=ex.overrides)
        setup = engine.build_setup(cfg, reference=reference, plant=plant)
        reference = setup.reference
        t0 = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = engine.run(setup)
        seconds[ex.key] = time.perf_counter() - t0
        engine.write_run(runs_dir / ex.key, setup, res)
        last = res.errors[-1]
        print(f"{ex.key:22s} {n_it:2d} it  {seconds[ex.key]:6.1f} s  final e_max "
              + " ".join(f"{v:.2e}" for v in last.e_max_deg)
              + (f"  [{len(caught)} warning(s): {caught[0].message}]" if caught else ""),
              flush=True)
    return seconds


# -- figures -------------------------------------------------------------------------------
def _plt() -> Any:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def figures(runs_dir: Path, fig_dir: Path) -> list[Path]:
    plt = _plt()
    fig_dir.mkdir(parents=True, exist_ok=True)
    out: list[Path] = []
    fa = read_summary(runs_dir / "fuzzy_adaptive")
    fa_err = read_errors(runs_dir / "fuzzy_adaptive")
    its = fa["iterations"]
    first, last = its[0].iteration, its[-1].iteration

    t, e_first = fa_err[first].t, fa_err[first].e
    e_last, de_last = fa_err[last].e, fa_err[last].de
    out.append(_joint_grid(
        [(f"iteration {first}", "-", t, e_first), (f"iteration {last}", "--", t, e_last)],
        "e [deg]", "Figure 9: joint errors, first and last iteration (fuzzy adaptive ILC)",
        fig_dir / "fig09_errors_first_last.png"))

    fig, ax = plt.subplots(figsize=(7, 4.5))  # Figure 10
    rms = np.array([it.e_rms_deg for it in its])
    for j in range(4):
        ax.semilogy(range(1, len(its) + 1), rms[:, j], "o-", label=f"joint {j + 1}")
    ax.set_xlabel("iteration")
    ax.set_ylabel("E_rms [deg]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    ax.set_title("Figure 10: E_rms against iteration (fuzzy adaptive ILC)")
    out.append(_save(fig, fig_dir / "fig10_erms_iterations.png"))

    dist_err = read_errors(runs_dir / "fuzzy_adaptive_dist")
    t_d, e_d = dist_err[max(dist_err)].t, dist_err[max(dist_err)].e
    out.append(_joint_grid(
        [("without disturbance", "-", t, e_last), ("with both disturbances", "--", t_d, e_d)],
        "e [deg]", f"Figure 11: errors in the last iteration ({last}) with/without disturbance",
        fig_dir / "fig11_disturbance.png"))

    out.append(_joint_grid(
        [("", "-", t, de_last)], "de [deg/s]",
        f"Figure 12: velocity errors in the last iteration ({last})",
        fig_dir / "fig12_velocity_errors.png"))

    fig, ax = plt.subplots(figsize=(8, 4.5))  # Figure 13
    keys = ["d_ilc_no_ff", "pd_ilc_no_ff", "d_ilc", "pd_ilc", "fuzzy_adaptive", "noilc"]
    labels = ["D, no ff", "PD, no ff", "D-type", "PD-type", "fuzzy adaptive", "noilc"]
    last = [read_summary(runs_dir / k)["iterations"] for k in keys]
    init = [max(its[0].e_max_deg) for its in last]
    fin = [max(its[-1].e_max_deg) for its in last]
    fin_cont = [max(its[-1].e_cont_max_deg) for its in last]
    x = np.arange(len(keys))
    ax.bar(x - 0.27, init, 0.27, label="initial (iteration 1), at the samples")
    ax.bar(x, fin, 0.27, label="final, at the samples")
    ax.bar(x + 0.27, fin_cont, 0.27, label="final, continuous (between samples too)")
    ax.set_yscale("log")
    ax.set_xticks(x, labels)
    ax.set_ylabel("max |e| over joints [deg]")
    ax.legend()
    ax.grid(True, axis="y", which="both", alpha=0.3)
    for i, key in enumerate(("d_ilc", "pd_ilc", "fuzzy_adaptive_ilc")):
        xi = (0, 1, 4)[i]
        ax.plot([xi - 0.27, xi], PAPER_FIG13[key], "k_", ms=14, mew=2,
                label="paper (D, PD: its ref. [34])" if i == 0 else None)
    ax.legend(fontsize=8)
    ax.set_title("Figure 13: initial and final maximum errors (ours: bars)")
    out.append(_save(fig, fig_dir / "fig13_comparison.png"))

    fig, ax = plt.subplots(figsize=(7, 4.5))  # ablation
    for key, lab in (("fuzzy_adaptive", "full law"), ("ablation_no_fuzzy", "fuzzy off"),
                     ("ablation_no_adaptive", "adaptive off"),
                     ("ablation_no_robust", "robust off"), ("non_repeating", "non-repeating")):
        s = read_summary(runs_dir / key)["iterations"]
        ax.semilogy([i.iteration for i in s], [max(i.e_rms_deg) for i in s], "o-", label=lab)
    ax.set_xlabel("iteration")
    ax.set_ylabel("max over joints of E_rms [deg]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    ax.set_title("Ablation of the fuzzy adaptive ILC")
    out.append(_save(fig, fig_dir / "ablation.png"))
    return out


def _joint_grid(curves: list[tuple[str, str, np.ndarray, np.ndarray]], ylabel: str,
                title: str, path: Path) -> Path:
    """One panel per joint; each curve is (label, style, t [s], values (N, 4) in rad[/s])."""
    fig, axes = _plt().subplots(2, 2, figsize=(9, 6), sharex=True)
    for j, ax in enumerate(axes.flat):
        for label, style, t, values in curves:
            ax.plot(t, np.degrees(values[:, j]), style, label=label or None)
        ax.set_title(f"joint {j + 1}")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    if len(curves) > 1:
        axes[0, 0].legend()
    fig.suptitle(title)
    return _save(fig, path)


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


# -- results page --------------------------------------------------------------------------
def _f(v: float) -> str:
    return f"{v:.2e}"


def _row(cells: Sequence[Any]) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _ok(flag: bool) -> str:
    return "met" if flag else "**missed**"


def _cells(values: Sequence[Any]) -> str:
    """The inner cells of a table row: 'a | b | c'."""
    return " | ".join(str(v) for v in values)


def _errors(values: Sequence[float]) -> str:
    return ", ".join(_f(v) for v in values)


def page_fields(runs_dir: Path, fig_rel: str, seconds: dict[str, float] | None,
                facts: dict[str, Any], controller: Any) -> dict[str, str]:
    """Every ${name} of templates/results.md.in, from the run folders and `facts`."""
    s = {ex.key: read_summary(runs_dir / ex.key) for ex in EXPERIMENTS}
    fa: list[IterationErrors] = s["fuzzy_adaptive"]["iterations"]
    n_it = len(fa)
    rms = np.array([i.e_rms_deg for i in fa])
    red1 = reduction(fa[0].e_rms_deg, fa[1].e_rms_deg) if n_it > 1 else [float("nan")] * 4
    final_max = np.array(fa[-1].e_max_deg)
    falls = bool(np.all(np.diff(rms, axis=0) < 0.0))
    fin = {k: max(s[k]["iterations"][-1].e_max_deg) for k in ("d_ilc", "pd_ilc",
                                                              "fuzzy_adaptive")}
    init = {k: max(s[k]["iterations"][0].e_max_deg) for k in fin}
    cont = {k: max(s[k]["iterations"][-1].e_cont_max_deg) for k in fin}
    dist_max = max(s["fuzzy_adaptive_dist"]["iterations"][-1].e_max_deg)
    stab = s["fuzzy_adaptive"].get("stability") or {}
    fa_last, dist_last = fa[-1], s["fuzzy_adaptive_dist"]["iterations"][-1]
    comparison = []
    for key, label in (("d_ilc", "D-type"), ("pd_ilc", "PD-type"),
                       ("fuzzy_adaptive_ilc", "fuzzy adaptive")):
        run = "fuzzy_adaptive" if key == "fuzzy_adaptive_ilc" else key
        comparison.append(_row([label, PAPER_FIG13[key][0], _f(init[run]),
                                _f(PAPER_FIG13[key][1]), _f(fin[run]), _f(cont[run])]))
    for key, label in (("ocl_pd_ilc", "open-closed-loop PD-ILC (Eq. 6-7)"),
                       ("feedforward_pd", "feedforward PD (Figure 8)")):
        it = s[key]["iterations"]
        comparison.append(_row([label, "-", _f(max(it[0].e_max_deg)), "-",
                                _f(max(it[-1].e_max_deg)), _f(max(it[-1].e_cont_max_deg))]))
    ablation = [_row([ex.title, _f(max(s[ex.key]["iterations"][0].e_rms_deg)),
                      _f(max(s[ex.key]["iterations"][-1].e_rms_deg)),
                      _f(max(s[ex.key]["iterations"][-1].e_max_deg))]) for ex in EXPERIMENTS]
    table4 = [_row([j + 1, _f(PAPER_TABLE4["e_max"][j]), _f(fa_last.e_max_deg[j]),
                    _f(fa_last.e_cont_max_deg[j]), _f(PAPER_TABLE4["e_ave"][j]),
                    _f(fa_last.e_ave_deg[j]), _f(PAPER_TABLE4["e_rms"][j]),
                    _f(fa_last.e_rms_deg[j]), _f(fa_last.e_cont_rms_deg[j])])
              for j in range(4)]
    lg, sec = facts["gains"], facts["sections"]  # each law's own config (its section)
    d, pd, ocl = sec["d_ilc"], sec["pd_ilc"], sec["ocl_pd_ilc"]
    used = {"d_ilc": f"Gd = {d.gamma_d[0]:g} ({d.gamma_d[0] / controller.kd0[0]:.4f}"
                     " Kd0)",
            "pd_ilc": f"Gp = {pd.gamma_p[0]:g}, Gd = {pd.gamma_d[0]:g}; backbone "
                      f"c = {sec['fuzzy_adaptive_ilc'].backbone_gain:g}",
            "ocl_pd_ilc": f"c = {ocl.gain:g}"}
    gains = [_row([k, f"{r.gain:.4f}", f"{r.norm:.4f}", f"{r.radius:.4f}", used[k]])
             for k, r in lg.reports.items()]
    nan = float("nan")
    no = s["noilc"]["iterations"]
    no_final = np.array(no[-1].e_max_deg)
    no_rms = np.array([i.e_rms_deg for i in no])
    no_dist = max(s["noilc_dist"]["iterations"][-1].e_max_deg)
    no_noise = max(s["noilc_noise"]["iterations"][-1].e_max_deg)
    floor = sensor_floor(facts["reference"], len(s["noilc_noise"]["iterations"]))
    fin4 = {"noilc": max(no_final), "fuzzy adaptive": fin["fuzzy_adaptive"],
            "PD-type": fin["pd_ilc"], "D-type": fin["d_ilc"]}
    order = sorted(fin4, key=fin4.get)
    for key, label in (("d_ilc_no_ff", "D-type, no feedforward"),
                       ("pd_ilc_no_ff", "PD-type, no feedforward")):
        it = s[key]["iterations"]
        paper = PAPER_FIG13[key.removesuffix("_no_ff")]
        comparison.append(_row([label, f"{paper[0]} ({PAPER_REF34})", _f(max(it[0].e_max_deg)),
                                f"{_f(paper[1])} ({PAPER_REF34})", _f(max(it[-1].e_max_deg)),
                                _f(max(it[-1].e_cont_max_deg))]))
    it = s["noilc"]["iterations"]
    comparison.append(_row(["noilc (beyond the paper)", "-", _f(max(it[0].e_max_deg)), "-",
                            _f(max(it[-1].e_max_deg)), _f(max(it[-1].e_cont_max_deg))]))
    cond_text, cond_ok = facts.get("paper_conditions", ("not measured", False))
    counts = load_experiment(iterations=1, overrides=NOISE).scenario.sensor.counts_per_rev
    return {
        **study_truth.fields(runs_dir, s, _ok, counts),
        "diagnosis": facts.get("diagnosis", ""),
        "sweep_section": facts.get("sweep_section", ""),
        "paper_cond_text": cond_text, "paper_cond_ok": _ok(cond_ok),
        "noilc_final_text": _errors(no_final),
        "noilc_final_ok": _ok(bool(np.all(no_final <= TARGET_NOILC))),
        "noilc_falls_ok": _ok(bool(np.all(np.diff(no_rms, axis=0) < 0.0))),
        "noilc_falls_text": "falls every time" if np.all(np.diff(no_rms, axis=0) < 0.0)
        else "does not fall every time",
        "noilc_dist_text": f"{_f(no_dist)} vs {_f(max(no_final))} "
                           f"({no_dist / max(no_final):.2f}x)",
        "noilc_dist_ok": _ok(no_dist <= 2.0 * max(no_final)),
        "noilc_noise_text": f"{_f(no_noise)} vs sensor floor {_f(floor)} "
                            f"({no_noise / floor:.2f}x)",
        "noilc_noise_ok": _ok(no_noise <= 2.0 * floor),
        "rank4_text": " < ".join(f"{k} {_f(fin4[k])}" for k in order),
        "rank4_ok": _ok(order == ["noilc", "fuzzy adaptive", "PD-type", "D-type"]),
        "n_it": str(n_it), "fig_rel": fig_rel,
        "falls_text": "falls every time" if falls else "does not fall every time",
        "falls_ok": _ok(falls),
        "red1_text": ", ".join(f"{100 * r:.1f} %" for r in red1),
        "red1_ok": _ok(bool(np.all(np.array(red1) >= 0.35))),
        "final_max_text": _errors(final_max),
        "final_max_ok": _ok(bool(np.all(final_max <= TARGET_FINAL_MAX))),
        "rank_text": f"{_f(fin['fuzzy_adaptive'])} / {_f(fin['pd_ilc'])} / {_f(fin['d_ilc'])}",
        "rank_ok": _ok(fin["fuzzy_adaptive"] < fin["pd_ilc"] < fin["d_ilc"]),
        "dist_text": f"{_f(dist_max)} vs {_f(fin['fuzzy_adaptive'])} "
                     f"({dist_max / fin['fuzzy_adaptive']:.2f}x)",
        "dist_ok": _ok(dist_max <= 2.0 * fin["fuzzy_adaptive"]),
        "erms_rows": "\n".join(_row([it.iteration] + [_f(v) for v in it.e_rms_deg])
                               for it in fa),
        "paper_reduction": _cells([f"{100 * r:.1f} %" for r in PAPER_FIRST_REDUCTION]),
        "ours_reduction": _cells([f"{100 * r:.1f} %" for r in red1]),
        "table4_rows": "\n".join(table4),
        "last_e_max": _errors(fa_last.e_max_deg), "last_ev_max": _errors(fa_last.ev_max_deg_s),
        "dist_e_max": _errors(dist_last.e_max_deg),
        "dist_ev_max": _errors(dist_last.ev_max_deg_s),
        "comparison_rows": "\n".join(comparison), "ablation_rows": "\n".join(ablation),
        "r08": f"{spectral_radius(0.08, 2.4e4, 120.0, 1e-3):.3f}",
        "radius_nominal": f"{stab.get('radius_nominal', nan):.3f}",
        "outcome": str(stab.get("outcome")), "worst_corner": str(stab.get("worst_corner")),
        "radius_worst": f"{stab.get('radius_worst', nan):.3f}",
        "min_inertia": f"{stab.get('min_inertia_diag', nan):.3f}",
        "run_time_section": _run_time_section(s, seconds),
        "gains_rows": "\n".join(gains), "q_cutoff_computed": f"{lg.q_cutoff:.2f}",
        "q_cutoff_used": f"{sec['fuzzy_adaptive_ilc'].q_cutoff:g}",
        "plant_eig": facts["plant_eig"], "lumped_eig": facts["lumped_eig"],
        "radius": f"{facts['radius']:.3f}", "pd_norm": f"{lg.reports['pd_ilc'].norm:.4f}",
        "pd_scale": f"{lg.pd_scale:.4f}", "d_norm": f"{lg.reports['d_ilc'].norm:.4f}",
        "d_scale": f"{lg.d_scale:.4f}",
        "q_cutoff": f"{sec['fuzzy_adaptive_ilc'].q_cutoff:.1f}",
        "viscous": str(facts["viscous"]), "coulomb": str(facts["coulomb"]),
        "ff_erms": _errors(s["feedforward_pd"]["iterations"][0].e_rms_deg),
        "dense_points": str(fa_last.dense_points),
    }


def _run_time_section(s: dict[str, Any], seconds: dict[str, float] | None) -> str:
    """The optional 'Run time' section (only when the study ran here), with its blank line."""
    if not seconds:
        return ""
    rows = [_row(["run", "iterations", "seconds", "ms per iteration"]), _row(["---"] * 4)]
    for ex in EXPERIMENTS:
        if ex.key in seconds:
            n = len(s[ex.key]["iterations"])
            rows.append(_row([ex.key, n, f"{seconds[ex.key]:.1f}",
                              f"{1e3 * seconds[ex.key] / n:.0f}"]))
    return ("## Run time\n\n" + "\n".join(rows) + "\n\nThe paper reports 0.3-0.5 s per "
            "iteration (Matlab/Simscape, i5-9400f).\n\n")


def results_page(runs_dir: Path, fig_rel: str, seconds: dict[str, float] | None = None,
                 facts: dict[str, Any] | None = None) -> str:
    """docs/results.md: templates/results.md.in filled by `page_fields`."""
    facts = _model_facts(runs_dir) if facts is None else facts
    text = resources.files("scara_study").joinpath(TEMPLATE).read_text()
    controller = load_experiment(iterations=1).controller
    return Template(text).substitute(page_fields(runs_dir, fig_rel, seconds, facts, controller))


TEMPLATE = "templates/results.md.in"


def _model_facts(runs_dir: Path) -> dict[str, Any]:
    """Mid-path inertia eigenvalues of plant and nominal model, and the loop radius."""
    from scara_sim.kinematics import Kinematics
    from scara_sim.lumped import LumpedDynamics
    from scara_sim.params import load_robot_params
    from scara_sim.plant import load_plant_config, make_plant
    from scara_traj.path import load_path_config, make_reference

    cfg = load_experiment(iterations=1)
    robot = load_robot_params(cfg.files.robot)
    ref = make_reference(load_path_config(cfg.files.trajectory), Kinematics(robot))
    q = ref.q[ref.n_samples // 2]
    plant = make_plant(load_plant_config(cfg.files.plant), robot)
    fmt = lambda m: ", ".join(f"{v:.2f}" for v in np.linalg.eigvalsh(m))  # noqa: E731
    stab = read_summary(runs_dir / "fuzzy_adaptive").get("stability") or {}
    from scara_control.gain_design import compute_learning_gains
    lg = compute_learning_gains(LumpedDynamics(cfg.nominal), ref, cfg.controller.kp0,
                                cfg.controller.kd0, cfg.sections["ocl_pd_ilc"].alpha,
                                cfg.sections["ocl_pd_ilc"].beta)
    fr = load_plant_config(cfg.files.plant).friction
    return {"viscous": fr.viscous, "coulomb": fr.coulomb, "gains": lg,
            "sections": cfg.sections,
            "reference": ref,
            "plant_eig": fmt(plant.model.mass_matrix(q)),
            "lumped_eig": fmt(LumpedDynamics(cfg.nominal).mass_matrix(q)),
            "radius": float(stab.get("radius_nominal", float("nan")))}


SWEEP_FOLDER = "sweep_mismatch100"  # scripts/run_study.sh runs params/sweeps/mismatch100.yaml


def sweep_section(folder: Path, docs: Path) -> str:
    """'Across N mismatch draws' from the study's sweep folder, or a line saying how to
    make it."""
    from scara_study.sweep.report import study_section

    if not (folder / "results.parquet").is_file():
        return ("## Across mismatch draws\n\nNot run here: `scripts/sweep.sh "
                f"params/sweeps/mismatch100.yaml --out {folder}` (part of "
                "`scripts/run_study.sh`).\n")
    return study_section(folder, docs / "figures", "figures")


def sensor_floor(ref: Any, iteration: int) -> float:
    """max |q_meas - q| [deg] of the sensor alone (noise + quantisation) in `iteration`
    along the path: what no controller gets below in the measured error."""
    from scara_sim.disturbance import Sensor

    cfg = load_experiment(iterations=1, overrides=NOISE)
    sensor = Sensor(cfg.scenario.sensor, cfg.scenario.seed, ref.n_samples)
    worst = max(float(np.max(np.abs(sensor.measure(q, dq, iteration, n)[0] - q)))
                for n, (q, dq) in enumerate(zip(ref.q, ref.dq)))
    return float(np.degrees(worst))


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m scara_study.study", description=__doc__)
    ap.add_argument("--iterations", type=int, default=15)
    ap.add_argument("--runs", type=Path, default=Path("runs/study"))
    ap.add_argument("--docs", type=Path, default=Path("docs"))
    ap.add_argument("--only", nargs="*", default=None, help="experiment keys to (re)run")
    ap.add_argument("--no-run", action="store_true", help="only figures and page")
    args = ap.parse_args(argv)
    from scara_study import diagnosis

    seconds = None
    diag_dir = args.runs / "diagnosis"
    if not args.no_run:
        seconds = run_all(args.runs, args.iterations, args.only)
        if not args.only:
            diagnosis.run_all(diag_dir)
    figures(args.runs, args.docs / "figures")
    data = json.loads((diag_dir / "diagnosis.json").read_text())
    diagnosis.figure(data, args.docs / "figures" / "sampling.png")
    facts = _model_facts(args.runs)
    facts["diagnosis"] = diagnosis.section(data, "figures")
    facts["paper_conditions"] = diagnosis.paper_conditions(data)
    facts["sweep_section"] = sweep_section(args.runs / SWEEP_FOLDER, args.docs)
    page = results_page(args.runs, "figures", seconds, facts)
    (args.docs / "results.md").write_text(page)
    print(f"wrote {args.docs / 'results.md'} and {args.docs / 'figures'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
