"""The paper's study (Section 4), regenerated: runs, figures and docs/results.md.

    python -m scara_control.study [--iterations 15] [--runs DIR] [--docs docs]

Every number on the results page comes from the run folders written here (summary.json,
errors.csv); the paper's numbers are quoted beside them for comparison only.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from scara_control import engine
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
    Experiment("feedforward_pd", "torque feedforward PD (Figure 8), no learning",
               {"controller.name": "feedforward_pd"}, 2),
    Experiment("ablation_no_fuzzy", "ablation: fuzzy off", {"controller.fuzzy_enabled": False}),
    Experiment("ablation_no_adaptive", "ablation: adaptive term off",
               {"controller.adaptive.enabled": False}),
    Experiment("ablation_no_robust", "ablation: robust term off",
               {"controller.robust.enabled": False}),
    Experiment("non_repeating", "fuzzy adaptive ILC, random phase + noise + quantisation",
               {"disturbance.random_phase.enabled": True, "sensor.noise_enabled": True,
                "sensor.quantization_enabled": True}),
)


def run_all(runs_dir: Path, iterations: int, only: Sequence[str] | None = None
            ) -> dict[str, float]:
    """Run the experiments into runs_dir/<key>; returns wall seconds per experiment."""
    from scara_sim.params import load_robot_params
    from scara_sim.plant import Plant, load_plant_config

    cfg0 = load_experiment(iterations=1)
    plant = Plant(None, load_plant_config(cfg0.files.plant), load_robot_params(cfg0.files.robot))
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

    t, e_first, _ = fa_err[first]
    t, e_last, de_last = fa_err[last]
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
    t_d, e_d, _ = dist_err[max(dist_err)]
    out.append(_joint_grid(
        [("without disturbance", "-", t, e_last), ("with both disturbances", "--", t_d, e_d)],
        "e [deg]", f"Figure 11: errors in the last iteration ({last}) with/without disturbance",
        fig_dir / "fig11_disturbance.png"))

    out.append(_joint_grid(
        [("", "-", t, de_last)], "de [deg/s]",
        f"Figure 12: velocity errors in the last iteration ({last})",
        fig_dir / "fig12_velocity_errors.png"))

    fig, ax = plt.subplots(figsize=(7, 4.5))  # Figure 13
    keys = ["d_ilc", "pd_ilc", "fuzzy_adaptive"]
    labels = ["D-type", "PD-type", "fuzzy adaptive"]
    init = [max(read_summary(runs_dir / k)["iterations"][0].e_max_deg) for k in keys]
    fin = [max(read_summary(runs_dir / k)["iterations"][-1].e_max_deg) for k in keys]
    x = np.arange(len(keys))
    ax.bar(x - 0.2, init, 0.4, label="initial (iteration 1)")
    ax.bar(x + 0.2, fin, 0.4, label="final")
    ax.set_yscale("log")
    ax.set_xticks(x, labels)
    ax.set_ylabel("max |e| over joints [deg]")
    ax.legend()
    ax.grid(True, axis="y", which="both", alpha=0.3)
    ax.set_title("Figure 13: initial and final maximum errors")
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


def results_page(runs_dir: Path, fig_rel: str, seconds: dict[str, float] | None = None) -> str:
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
    dist_max = max(s["fuzzy_adaptive_dist"]["iterations"][-1].e_max_deg)
    stab = s["fuzzy_adaptive"].get("stability") or {}
    ff = s["feedforward_pd"]["iterations"][0]
    L: list[str] = []
    a = L.append
    a("# Results: the paper's study reproduced")
    a("")
    a("Generated by `scripts/run_study.sh` (`python -m scara_control.study`) from the run "
      "folders it writes; nothing on this page is typed in by hand except the paper's "
      "numbers and the explanations. Default scenario: the plant is the Pinocchio model "
      "(params/plant.yaml, params/robot.yaml); the controller knows only the lumped "
      "nominal model of Eq. 2-3 with every mass 12-15 % off (params/controller.yaml "
      "`nominal.*`); no disturbance or sensor error unless stated. "
      f"{n_it} iterations of the 0.25 s path, 1 ms ZOH, paper gains (Eq. 26-27).")
    a("")
    a("## Targets")
    a("")
    a(_row(["target", "ours", "verdict"]))
    a(_row(["---"] * 3))
    a(_row(["E_rms falls on every joint at every iteration 1..15",
            "falls every time" if falls else "does not fall every time", _ok(falls)]))
    ok_red = bool(np.all(np.array(red1) >= 0.35))
    a(_row(["first learning iteration cuts E_rms >= 35 % on every joint",
            ", ".join(f"{100 * r:.1f} %" for r in red1), _ok(ok_red)]))
    ok_fin = bool(np.all(final_max <= TARGET_FINAL_MAX))
    a(_row(["final max error <= 0.7e-4 deg on every joint",
            ", ".join(_f(v) for v in final_max), _ok(ok_fin)]))
    ok_rank = fin["fuzzy_adaptive"] < fin["pd_ilc"] < fin["d_ilc"]
    a(_row(["final max error: fuzzy adaptive < PD-type < D-type",
            f"{_f(fin['fuzzy_adaptive'])} / {_f(fin['pd_ilc'])} / {_f(fin['d_ilc'])}",
            _ok(ok_rank)]))
    ok_dist = dist_max <= 2.0 * fin["fuzzy_adaptive"]
    a(_row(["with both disturbances: final max error within 2x of undisturbed",
            f"{_f(dist_max)} vs {_f(fin['fuzzy_adaptive'])} "
            f"({dist_max / fin['fuzzy_adaptive']:.2f}x)", _ok(ok_dist)]))
    a("")
    a("## E_rms per iteration, fuzzy adaptive ILC (Figure 10)")
    a("")
    a(f"![Figure 10]({fig_rel}/fig10_erms_iterations.png)")
    a("")
    a(_row(["iteration", "joint 1 [deg]", "joint 2 [deg]", "joint 3 [deg]", "joint 4 [deg]"]))
    a(_row(["---"] * 5))
    for it in fa:
        a(_row([it.iteration] + [_f(v) for v in it.e_rms_deg]))
    a("")
    a("Reduction of E_rms by the first learning iteration (1 -> 2):")
    a("")
    a(_row(["", "joint 1", "joint 2", "joint 3", "joint 4"]))
    a(_row(["---"] * 5))
    a(_row(["paper"] + [f"{100 * r:.1f} %" for r in PAPER_FIRST_REDUCTION]))
    a(_row(["ours"] + [f"{100 * r:.1f} %" for r in red1]))
    a("")
    a("## Final errors (Table 4)")
    a("")
    a(_row(["joint", "E_max paper", "E_max ours", "E_ave paper", "E_ave ours",
            "E_rms paper", "E_rms ours"]))
    a(_row(["---"] * 7))
    for j in range(4):
        a(_row([j + 1, _f(PAPER_TABLE4["e_max"][j]), _f(fa[-1].e_max_deg[j]),
                _f(PAPER_TABLE4["e_ave"][j]), _f(fa[-1].e_ave_deg[j]),
                _f(PAPER_TABLE4["e_rms"][j]), _f(fa[-1].e_rms_deg[j])]))
    a("")
    a("All in degrees (the paper's Table 4 gives no unit; its text says degrees).")
    a("")
    a("## Errors over time (Figures 9, 11, 12)")
    a("")
    a(f"![Figure 9]({fig_rel}/fig09_errors_first_last.png)")
    a("")
    a(f"![Figure 11]({fig_rel}/fig11_disturbance.png)")
    a("")
    a(f"![Figure 12]({fig_rel}/fig12_velocity_errors.png)")
    a("")
    fa_last, dist_last = fa[-1], s["fuzzy_adaptive_dist"]["iterations"][-1]
    a(_row(["last iteration", "e_max joints 1-4 [deg]", "ev_max joints 1-4 [deg/s]"]))
    a(_row(["---"] * 3))
    a(_row(["without disturbance", ", ".join(_f(v) for v in fa_last.e_max_deg),
            ", ".join(_f(v) for v in fa_last.ev_max_deg_s)]))
    a(_row(["both disturbances", ", ".join(_f(v) for v in dist_last.e_max_deg),
            ", ".join(_f(v) for v in dist_last.ev_max_deg_s)]))
    a("")
    a("## Comparison of ILC laws (Figure 13)")
    a("")
    a(f"![Figure 13]({fig_rel}/fig13_comparison.png)")
    a("")
    a(_row(["law", "initial max paper [deg]", "initial max ours", "final max paper",
            "final max ours"]))
    a(_row(["---"] * 5))
    for key, lab in (("d_ilc", "D-type"), ("pd_ilc", "PD-type"),
                     ("fuzzy_adaptive_ilc", "fuzzy adaptive")):
        k2 = "fuzzy_adaptive" if key == "fuzzy_adaptive_ilc" else key
        a(_row([lab, PAPER_FIG13[key][0], _f(init[k2]), _f(PAPER_FIG13[key][1]),
                _f(fin[k2])]))
    for key, lab in (("ocl_pd_ilc", "open-closed-loop PD-ILC (Eq. 6-7)"),
                     ("feedforward_pd", "feedforward PD (Figure 8)")):
        it = s[key]["iterations"]
        a(_row([lab, "-", _f(max(it[0].e_max_deg)), "-", _f(max(it[-1].e_max_deg))]))
    a("")
    a("## Ablation and non-repeating disturbances")
    a("")
    a(f"![Ablation]({fig_rel}/ablation.png)")
    a("")
    a(_row(["run", "E_rms it. 1 (max joint) [deg]", "E_rms last", "e_max last"]))
    a(_row(["---"] * 4))
    for ex in EXPERIMENTS:
        it = s[ex.key]["iterations"]
        a(_row([ex.title, _f(max(it[0].e_rms_deg)), _f(max(it[-1].e_rms_deg)),
                _f(max(it[-1].e_max_deg))]))
    a("")
    a("## Discrete loop stability")
    a("")
    r08 = spectral_radius(0.08, 2.4e4, 120.0, 1e-3)
    a(f"Single joint, 0.08 kg m^2, Kp = 2.4e4, Kd = 120, 1 ms ZOH: spectral radius "
      f"{r08:.3f}. Along the path with the plant's inertia and the fuzzy adaptive law's "
      f"linear gains: {stab.get('radius_nominal', float('nan')):.3f} (outcome "
      f"{stab.get('outcome')}); worst fuzzy gain corner {stab.get('worst_corner')}: "
      f"{stab.get('radius_worst', float('nan')):.3f}. Smallest diagonal plant inertia "
      f"{stab.get('min_inertia_diag', float('nan')):.3f} kg m^2.")
    a("")
    if seconds:
        a("## Run time")
        a("")
        a(_row(["run", "iterations", "seconds", "ms per iteration"]))
        a(_row(["---"] * 4))
        for ex in EXPERIMENTS:
            if ex.key in seconds:
                n = len(s[ex.key]["iterations"])
                a(_row([ex.key, n, f"{seconds[ex.key]:.1f}",
                        f"{1e3 * seconds[ex.key] / n:.0f}"]))
        a("")
        a("The paper reports 0.3-0.5 s per iteration (Matlab/Simscape, i5-9400f).")
        a("")
    a("## Why targets are missed")
    a("")
    a(NOTES_FILE_MARKER)
    a("")
    a(f"First-iteration feedforward PD (no learning): E_rms "
      + ", ".join(_f(v) for v in ff.e_rms_deg) + " deg.")
    return "\n".join(L) + "\n"


NOTES_FILE_MARKER = "<!-- notes -->"
NOTES = """\
Measured causes, not guesses (reproduce with `python -m scara_control.engine`):

1. **The plant has a heavy mode the nominal model lacks.** Mid-path, the Pinocchio
   plant's joint inertia has eigenvalues {plant_eig} kg m^2, the lumped model's
   {lumped_eig}. The heaviest plant mode is the end-effector rotation driven through
   the lead screw (direction [-1, 1, -1, 1]; the ee inertia is reflected by (2 pi / h)^2),
   which Eq. 3a's diag[1, 1, 1, 0] leaves out. With Kp = 2.4e4, Kd = 120 that mode is
   lightly damped: the discrete loop's spectral radius along the path is {radius:.3f}.
2. **No memoryless learning gain is monotone at every frequency.** The lifted operator
   I - c Gamma G of the nominal loop has 2-norm {pd_norm:.4f} at its best PD-type scale
   c = {pd_scale:.4f} and {d_norm:.4f} for D-type at c = {d_scale:.4f}: barely below 1,
   because slow error components are learned slowly and components near the loop's
   resonance not at all. With the plant's own G the PD-type norm is above 1 (model
   mismatch), so the computed gains converge, but slowly. With learning gains equal to
   the feedback gains (c = 1, the previous setting) PD-type ILC cut the error by 76 % in
   one iteration and then diverged.
3. **The fuzzy adaptive ILC's floor is the Q filter.** Its Eq. 6 backbone learns fast
   below {q_cutoff:.1f} Hz; error content above the cutoff is not learned, and Eq. 10's
   gamma adds little once the backbone has removed the slow error. Without the filter the
   backbone's error stops falling after about 8 iterations and then grows; with the
   literal same-sample Eq. 10 update gamma drifts and the run diverges near iteration 15
   (both measured while choosing the readings; README).
4. **PD-type can end below the fuzzy adaptive law.** PD-type ILC has no Q filter, so it
   keeps learning above the cutoff, slowly; after 15 iterations its max error can be
   lower although every earlier iteration is worse (comparison table). We did not
   re-tune either law to restore the paper's ranking.
5. **The raw regressor is unstable at alpha = 82 in the same-sample reading.** Unscaled,
   alpha lambda_max(Phi Phi^T) is about 3.7e3 on y when gamma_k(n) acts in the step it is
   computed: a feedback gain the 1 ms loop cannot carry (the engine refuses it). Hence the
   normalised regressor (README).
6. The paper's 0.7e-4 deg final error belongs to a Simscape plant whose controller model
   matches it closely. Our default scenario keeps the mismatch honest: masses 12-15 %
   off, bar and end-effector inertia, joint friction (viscous {viscous} N m s/rad,
   Coulomb {coulomb} N m) and a lumped controller model. We did not retune the plant or
   the mismatch to approach the paper's number.
"""


def _model_facts(runs_dir: Path) -> dict[str, Any]:
    """Mid-path inertia eigenvalues of plant and nominal model, and the loop radius."""
    from scara_sim.kinematics import Kinematics
    from scara_sim.lumped import LumpedDynamics
    from scara_sim.params import load_robot_params
    from scara_sim.plant import Plant, load_plant_config
    from scara_traj.path import load_path_config, make_reference

    cfg = load_experiment(iterations=1)
    robot = load_robot_params(cfg.files.robot)
    ref = make_reference(load_path_config(cfg.files.trajectory), Kinematics(robot))
    q = ref.q[ref.n_samples // 2]
    plant = Plant(None, load_plant_config(cfg.files.plant), robot)
    fmt = lambda m: ", ".join(f"{v:.2f}" for v in np.linalg.eigvalsh(m))  # noqa: E731
    stab = read_summary(runs_dir / "fuzzy_adaptive").get("stability") or {}
    from scara_control.gain_design import compute_learning_gains
    c = cfg.controller
    lg = compute_learning_gains(LumpedDynamics(cfg.nominal), ref, c.kp0, c.kd0,
                                c.ilc.ocl_alpha, c.ilc.ocl_beta)
    fr = load_plant_config(cfg.files.plant).friction
    return {"pd_norm": lg.reports["pd_ilc"].norm, "pd_scale": lg.pd_scale,
            "d_norm": lg.reports["d_ilc"].norm, "d_scale": lg.d_scale,
            "q_cutoff": c.ilc.q_cutoff, "viscous": fr.viscous, "coulomb": fr.coulomb,
            "gains": lg,
            "plant_eig": fmt(plant.model.mass_matrix(q)),
            "lumped_eig": fmt(LumpedDynamics(cfg.nominal).mass_matrix(q)),
            "radius": float(stab.get("radius_nominal", float("nan")))}


def _gains_section(lg: Any, c: Any) -> str:
    """Computed learning gains (python -m scara_control.gain_design) beside the yaml's."""
    L = ["## Learning gains (computed from the nominal model)", "",
         "Rule (README): scale c minimising ||I - c Gamma G||_2 of the nominal model's lifted "
         "1 ms PD loop along the path; Q cutoff = lowest natural frequency "
         "sqrt(Kp0 / lambda_max(M)) / 2 pi of the nominal loop.", "",
         _row(["law", "computed c", "norm", "spectral radius", "params/controller.yaml"]),
         _row(["---"] * 5)]
    ilc = c.ilc
    used = {"d_ilc": f"Gd = {ilc.d_gamma_d[0]:g} ({ilc.d_gamma_d[0] / c.kd0[0]:.4f} Kd0)",
            "pd_ilc": f"Gp = {ilc.pd_gamma_p[0]:g}, Gd = {ilc.pd_gamma_d[0]:g}; backbone "
                      f"c = {ilc.backbone_gain:g}",
            "ocl_pd_ilc": f"c = {ilc.ocl_gain:g}"}
    for k, r in lg.reports.items():
        L.append(_row([k, f"{r.gain:.4f}", f"{r.norm:.4f}", f"{r.radius:.4f}", used[k]]))
    L += ["", f"Q cutoff: computed {lg.q_cutoff:.2f} Hz, used {ilc.q_cutoff:g} Hz.", "", ""]
    return "\n".join(L)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m scara_control.study", description=__doc__)
    ap.add_argument("--iterations", type=int, default=15)
    ap.add_argument("--runs", type=Path, default=Path("runs/study"))
    ap.add_argument("--docs", type=Path, default=Path("docs"))
    ap.add_argument("--only", nargs="*", default=None, help="experiment keys to (re)run")
    ap.add_argument("--no-run", action="store_true", help="only figures and page")
    args = ap.parse_args(argv)
    seconds = None
    if not args.no_run:
        seconds = run_all(args.runs, args.iterations, args.only)
    figures(args.runs, args.docs / "figures")
    page = results_page(args.runs, "figures", seconds)
    facts = _model_facts(args.runs)
    page = page.replace(NOTES_FILE_MARKER, NOTES.strip().format(**facts))
    gains = _gains_section(facts["gains"], load_experiment(iterations=1).controller)
    page = page.replace("## Why targets are missed", gains + "## Why targets are missed")
    (args.docs / "results.md").write_text(page)
    print(f"wrote {args.docs / 'results.md'} and {args.docs / 'figures'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
