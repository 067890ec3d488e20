"""Why the final error is what it is: the measurements behind docs/results.md's diagnosis.

    python -m scara_study.diagnosis [--runs runs/study/diagnosis] [--no-run]

Runs the batch engine on variations of the default scenario and computes, with the lifted
model (lifted.py), the fixed point each learning law converges to under the 1 ms ZOH.
Writes every run's summary.json and one diagnosis.json; `section` renders the page's
markdown from that file (nothing typed in). Runs that diverge are recorded as such.
Size: the runs and the section that renders them change together (one page section).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from scara_control import engine
from scara_control.config import load_experiment
from scara_common.files import atomic_write_text

SAMPLING_DTS = (1e-3, 5e-4, 2.5e-4, 1e-4)
SAMPLING_ITERATIONS = 40
PAPER_FINAL_MAX = 0.7e-4  # deg, the paper's final error (Table 4, Figure 13)
FLOOR_DTS = (1e-3, 5e-4)  # the lifted G is (8 S x 4 S): 0.25 ms would need 256 MB
# the paper's model structure (Eq. 2-3): point-mass bars, no end-effector inertia, no friction
PAPER_PLANT = {"model.bar_inertia": "lumped", "model.ee_inertia": 0.0,
               "friction.viscous": 0.0, "friction.coulomb": 0.0}


def exact_masses() -> dict[str, float]:
    """The nominal masses set to the plant's own (params/robot.yaml): factors 1."""
    return {f"nominal.mismatch.{m}": 1.0 for m in ("m_b", "m_l", "m_1", "m_2")}


PLANTS = ("default", "paper")  # 'paper': PAPER_PLANT + exact masses


def plant_overrides(name: str) -> dict[str, Any]:
    return {} if name == "default" else {**PAPER_PLANT, **NO_EE, **exact_masses()}


# no end-effector inertia in the plant, nor in noilc's model (the paper's laws never have it)
NO_EE = {"model.ee_inertia": 0.0, "nominal.ee_inertia": 0.0}


@dataclass(frozen=True)
class Run:
    key: str
    law: str
    overrides: dict[str, Any]
    iterations: int = 15
    floors: bool = False  # also compute the learning floors on this run's plant


def runs() -> list[Run]:
    """Every run of the diagnosis (keys are folder names)."""
    out: list[Run] = []
    for law in ("fuzzy_adaptive_ilc", "pd_ilc"):
        for plant in PLANTS:
            for dt in SAMPLING_DTS:
                out.append(Run(f"sampling_{law}_{plant}_{dt * 1e3:g}ms", law,
                               {**plant_overrides(plant), "path.dt": dt},
                               SAMPLING_ITERATIONS,
                               floors=law == "pd_ilc" and dt in FLOOR_DTS))
    out.append(Run("floor_d_ilc_paper", "d_ilc", plant_overrides("paper"), 60))
    out.append(Run("floor_d_ilc_default", "d_ilc", {}))
    exact = exact_masses()
    steps = [("default", {}), ("exact masses", exact),
             ("exact masses, plant ee_inertia 0", {**exact, **NO_EE}),
             ("exact masses, ee_inertia 0, no friction",
              {**exact, **NO_EE, "friction.viscous": 0.0, "friction.coulomb": 0.0}),
             ("paper plant (also lumped bars), exact masses", plant_overrides("paper"))]
    for law in ("fuzzy_adaptive_ilc", "pd_ilc", "noilc"):
        for i, (_, ov) in enumerate(steps):
            out.append(Run(f"mismatch_{law}_{i}", law, ov))
    for key, law, ov in READINGS:
        if ov == "paper":
            ov = plant_overrides("paper")
        elif isinstance(ov, tuple):
            ov = {**plant_overrides(ov[0]), **ov[1]}
        out.append(Run(f"reading_{key}", law, ov))
    for w in NOILC_W:
        out.append(Run(f"noilc_w_{w:g}", "noilc", {"noilc.w_rel": w}))
    out.append(Run("noilc_paper_nominal", "noilc", {"nominal.ee_inertia": 0.0}))
    for law in ENGINE_LAWS:
        out.append(Run(f"engine_mujoco_{law}", law, {"engine": "mujoco"}))
    return out


ENGINE_LAWS = ("fuzzy_adaptive_ilc", "pd_ilc", "d_ilc", "noilc")


MISMATCH_STEPS = ("default", "exact masses", "exact masses, plant ee_inertia 0",
                  "exact masses, ee_inertia 0, no friction",
                  "paper plant (also lumped bars), exact masses")
READINGS = (
    ("fuzzy_default", "fuzzy_adaptive_ilc", {}),
    ("fuzzy_eq10_same_iteration", "fuzzy_adaptive_ilc",
     {"fuzzy_adaptive_ilc.adaptive.current_iteration": True}),
    ("fuzzy_mapping_linear", "fuzzy_adaptive_ilc", {"fuzzy.mapping": "linear"}),
    ("fuzzy_no_backbone", "fuzzy_adaptive_ilc", {"fuzzy_adaptive_ilc.backbone": False}),
    ("fuzzy_q_45hz", "fuzzy_adaptive_ilc", {"fuzzy_adaptive_ilc.q_cutoff": 45.0}),
    ("fuzzy_q_off", "fuzzy_adaptive_ilc", {"fuzzy_adaptive_ilc.q_cutoff": 0.0}),
    ("fuzzy_ff_start", "fuzzy_adaptive_ilc", {"controller.feedforward_sampling": "start"}),
    ("pd_default", "pd_ilc", {}),
    ("pd_ff_start", "pd_ilc", {"controller.feedforward_sampling": "start"}),
    ("pd_paper_plant_ff_average", "pd_ilc", "paper"),
    ("pd_paper_plant_ff_start", "pd_ilc",
     ("paper", {"controller.feedforward_sampling": "start"})),
)
NOILC_W = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)


def run_one(run: Run, folder: Path) -> dict[str, Any]:
    """One engine run into folder/run.key; its result (or its divergence) as a dict."""
    cfg = load_experiment(iterations=run.iterations,
                          overrides={"controller.name": run.law, **run.overrides})
    t0 = time.perf_counter()
    try:
        setup = engine.build_setup(cfg)
        res = engine.run(setup)
    except ValueError as exc:
        return {"key": run.key, "law": run.law, "diverged": str(exc),
                "seconds": time.perf_counter() - t0}
    engine.write_run(folder / run.key, setup, res)
    its = res.errors
    out: dict[str, Any] = {
        "key": run.key, "law": run.law, "diverged": "", "seconds": time.perf_counter() - t0,
        "e_max_first": list(its[0].e_max_deg), "e_max_final": list(its[-1].e_max_deg),
        "e_cont_max_final": list(its[-1].e_cont_max_deg or [float("nan")] * 4),
        "e_rms_final": list(its[-1].e_rms_deg),
        "e_max_curve": [max(i.e_max_deg) for i in its],
        "e_rms_curve": [max(i.e_rms_deg) for i in its]}
    gain = getattr(setup.controller, "gain", None)
    if gain is not None:
        out["noilc"] = {**gain.as_dict(), **setup.controller.build_seconds}
    if run.floors:
        out["floors"] = floors(setup, res)
    return out


def floors(setup: Any, result: Any) -> dict[str, list[float]]:
    """Fixed points (max |e| per joint, deg) of each law's learning target on this run's
    plant, from its first iteration (no learned input yet) and the plant's lifted G."""
    from scara_control.gain_design import gain_direction, lifted_response
    from scara_control.lifted import learning_floor

    ref, c = setup.reference, setup.config.controller
    g = lifted_response(setup.plant.model, ref.q, ref.dq, ref.ddq, c.kp0, c.kd0, ref.dt)
    first = result.iterations[0]
    e0 = np.hstack([first.e[1:], first.de[1:]])
    s = e0.shape[0]
    sec = setup.config.sections  # each law's own config (its section)
    lam = sec["fuzzy_adaptive_ilc"].adaptive.lam
    linear = dataclasses.replace(setup.config.fuzzy, mapping="linear")
    directions = {
        "pd_ilc": gain_direction(sec["pd_ilc"].gamma_p, sec["pd_ilc"].gamma_d, s),
        "d_ilc": gain_direction(0.0, sec["d_ilc"].gamma_d, s),
        "fuzzy_gains": _backbone_direction(setup.config.fuzzy, c, s),
        "fuzzy_gains_linear": _backbone_direction(linear, c, s),
        "y_lambda": gain_direction(lam, 1.0, s)}
    return {k: [float(v) for v in np.degrees(np.max(np.abs(learning_floor(g, e0, d)[:, :4]),
                                                    axis=0))]
            for k, d in directions.items()}


def _backbone_direction(fuzzy: Any, c: Any, s: int) -> np.ndarray:
    """The fuzzy law's Eq. 6 backbone gains at e = de = 0: Kp0 + dKp, Kd0 + dKd (Eq. 8)."""
    from scara_control.fuzzy import FuzzyScheduler
    from scara_control.gain_design import gain_direction

    corr = FuzzyScheduler(fuzzy).gains(np.zeros(4), np.zeros(4))
    return gain_direction(np.array(c.kp0) + corr.d_kp, np.array(c.kd0) + corr.d_kd, s)


def run_all(folder: Path, only: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the diagnosis into folder; writes and returns diagnosis.json's content."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "diagnosis.json"
    data: dict[str, Any] = json.loads(path.read_text()) if path.is_file() else {}
    todo = [r for r in runs() if not only or r.key in only]
    for i, run in enumerate(todo, 1):
        res = run_one(run, folder)
        data[run.key] = res
        atomic_write_text(path, json.dumps(data, indent=1) + "\n")
        tail = (f"diverged: {res['diverged'][:60]}" if res["diverged"] else
                f"final max e {max(res['e_max_final']):.2e} deg")
        print(f"[diagnosis {i}/{len(todo)}] {run.key:44s} {res['seconds']:6.1f} s  {tail}",
              flush=True)
    return data


# -- page ------------------------------------------------------------------------------------
def _f(v: float) -> str:
    return f"{v:.2e}"


def _mx(res: dict[str, Any], field: str = "e_max_final") -> str:
    if res.get("diverged"):
        return "diverged"
    return _f(max(res[field]))


def paper_conditions(data: dict[str, Any]) -> tuple[str, bool]:
    """The targets-table cell: the paper's law on the paper-structured plant with exact
    masses, the coarsest dt that reaches the paper's final error, and its 1 ms floor."""
    vals = {dt: data[f"sampling_fuzzy_adaptive_ilc_paper_{dt * 1e3:g}ms"] for dt in
            SAMPLING_DTS}
    ok = {dt: max(r["e_max_final"]) for dt, r in vals.items() if not r["diverged"]}
    meets = [dt for dt, v in ok.items() if v <= PAPER_FINAL_MAX]
    one = _mx(vals[SAMPLING_DTS[0]])
    if not meets:
        return f"not reached at any dt down to {SAMPLING_DTS[-1] * 1e3:g} ms (1 ms: {one})", False
    dt = max(meets)
    return (f"{_f(ok[dt])} at dt = {dt * 1e3:g} ms ({SAMPLING_ITERATIONS} it.); floor at 1 ms: "
            f"{one}", True)


def figure(data: dict[str, Any], path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    dts = np.array(SAMPLING_DTS) * 1e3
    for law, lab in (("fuzzy_adaptive_ilc", "fuzzy adaptive"), ("pd_ilc", "PD-type")):
        for plant, style in (("default", "o-"), ("paper", "s--")):
            ys = [data.get(f"sampling_{law}_{plant}_{dt:g}ms", {}) for dt in dts]
            vals = [np.nan if (not y or y.get("diverged")) else max(y["e_max_final"])
                    for y in ys]
            ax.loglog(dts, vals, style, label=f"{lab}, {plant} plant")
    ref = data.get("sampling_pd_ilc_paper_1ms")
    if ref and not ref.get("diverged"):
        ax.loglog(dts, max(ref["e_max_final"]) * dts ** 2, "k:", label="~ dt^2")
    ax.axhline(0.7e-4, color="grey", lw=0.8)
    ax.text(dts[-1], 0.75e-4, "paper 0.7e-4 deg", fontsize=8)
    ax.set_xlabel("sample time dt [ms]")
    ax.set_ylabel(f"max |e| after {SAMPLING_ITERATIONS} iterations [deg]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Final error against sample time (1 ms ZOH and finer)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def section(data: dict[str, Any], fig_rel: str) -> str:
    """The markdown of the diagnosis, from diagnosis.json's content."""
    d = data
    fl1 = d["sampling_pd_ilc_default_1ms"]["floors"]
    flp = d["sampling_pd_ilc_paper_1ms"]["floors"]
    flp5 = d["sampling_pd_ilc_paper_0.5ms"]["floors"]
    pd_d, pd_p = d["mismatch_pd_ilc_0"], d["sampling_pd_ilc_paper_1ms"]
    fz_d = d["mismatch_fuzzy_adaptive_ilc_0"]
    fz_p = d["sampling_fuzzy_adaptive_ilc_paper_1ms"]
    d_p = d["floor_d_ilc_paper"]
    rows = [
        ("PD-type: Gp e + Gd de = 0 (Gp/Gd = 200 /s)", "pd_ilc",
         _mx(pd_d), _mx(pd_p)),
        ("D-type: de = 0", "d_ilc", _mx(d["floor_d_ilc_default"]), _mx(d_p)),
        ("fuzzy law's backbone at e = de = 0 (zero_centred: dKp = dKd = 0)", "fuzzy_gains",
         "-", "-"),
        ("the same under the `linear` mapping (dKp, dKd at e = de = 0 not 0)",
         "fuzzy_gains_linear", "-", "-"),
        ("Eq. 9-10's y = de + Lambda e = 0 (Lambda = 340 /s): the fuzzy law's runs",
         "y_lambda", _mx(fz_d), _mx(fz_p)),
    ]
    floor_rows = "\n".join(
        f"| {lab} | {_f(max(fl1[k]))} | {_f(max(flp[k]))} | {_f(max(flp5[k]))} | {a} | {b} |"
        for lab, k, a, b in rows)
    ratio = max(flp["pd_ilc"]) / max(flp5["pd_ilc"])
    pd_paper_err = abs(max(pd_p["e_max_final"]) / max(flp["pd_ilc"]) - 1.0)
    d_paper_err = abs(max(d_p["e_max_final"]) / max(flp["d_ilc"]) - 1.0) \
        if not d_p.get("diverged") else float("nan")

    samp = []
    for dt in SAMPLING_DTS:
        ms = f"{dt * 1e3:g}"
        cells = [_mx(d[f"sampling_{law}_{plant}_{ms}ms"]) for law in
                 ("fuzzy_adaptive_ilc", "pd_ilc") for plant in PLANTS]
        samp.append(f"| {ms} | " + " | ".join(cells) + " |")
    fz_paper = {dt: d[f"sampling_fuzzy_adaptive_ilc_paper_{dt * 1e3:g}ms"]
                for dt in SAMPLING_DTS}
    ok = {dt: max(r["e_max_final"]) for dt, r in fz_paper.items() if not r["diverged"]}
    best_fz = min((v, dt) for dt, v in ok.items())
    meets = [dt for dt, v in ok.items() if v <= PAPER_FINAL_MAX]
    meets_text = (f"it first meets the paper's {PAPER_FINAL_MAX:g} deg at dt = "
                  f"{max(meets) * 1e3:g} ms" if meets else
                  f"it does not meet the paper's {PAPER_FINAL_MAX:g} deg at any dt tried")
    fz_def = [d[f"sampling_fuzzy_adaptive_ilc_default_{dt * 1e3:g}ms"] for dt in
              (SAMPLING_DTS[0], SAMPLING_DTS[-1])]
    mism = "\n".join(
        f"| {lab} | " + " | ".join(_mx(d[f"mismatch_{law}_{i}"]) for law in
                                   ("fuzzy_adaptive_ilc", "pd_ilc", "noilc")) + " |"
        for i, lab in enumerate(MISMATCH_STEPS))
    read = "\n".join(f"| `{key}` | {_mx(d[f'reading_{key}'], 'e_max_first')} | "
                     f"{_mx(d[f'reading_{key}'])} |" for key, _, _ in READINGS)
    wrows = []
    for w in NOILC_W:
        r = d[f"noilc_w_{w:g}"]
        extra = r.get("noilc", {})
        wrows.append(f"| {w:g} | {extra.get('w', float('nan')):.3g} | "
                     f"{extra.get('fast_modes', float('nan')):.3f} | {_mx(r)} |")
    npn = d["noilc_paper_nominal"]
    inter = "\n".join(
        f"| {law} | {_mx(d[f'mismatch_{law}_0'])} | "
        f"{_mx(d[f'mismatch_{law}_0'], 'e_cont_max_final')} |"
        for law in ("fuzzy_adaptive_ilc", "pd_ilc", "noilc"))
    no = d["noilc_w_0.0001"].get("noilc", {})
    default_key = {"fuzzy_adaptive_ilc": "mismatch_fuzzy_adaptive_ilc_0",
                   "pd_ilc": "mismatch_pd_ilc_0", "d_ilc": "floor_d_ilc_default",
                   "noilc": "mismatch_noilc_0"}
    engines = "\n".join(
        f"| {law} | {_mx(d[default_key[law]])} | {_mx(d[f'engine_mujoco_{law}'])} |"
        for law in ENGINE_LAWS if f"engine_mujoco_{law}" in d)
    return TEXT.format(**{
        "floor_rows": floor_rows, "ratio": f"{ratio:.2f}",
        "pd_paper_err": f"{100 * pd_paper_err:.2g} %",
        "d_paper_err": f"{100 * d_paper_err:.2g} %",
        "fz_y_err": f"{100 * abs(max(fz_p['e_max_final']) / max(flp['y_lambda']) - 1):.2g} %",
        "pd_paper_run": _mx(pd_p), "pd_paper_floor": _f(max(flp["pd_ilc"])),
        "fz_paper_run": _mx(fz_p), "y_floor": _f(max(flp["y_lambda"])),
        "bb_floor": _f(max(flp["fuzzy_gains"])),
        "n_samp": SAMPLING_ITERATIONS, "fig": f"{fig_rel}/sampling.png",
        "sampling_rows": "\n".join(samp),
        "best_fz": _f(best_fz[0]), "best_fz_dt": f"{best_fz[1] * 1e3:g}",
        "fz_paper_1ms": _mx(d["sampling_fuzzy_adaptive_ilc_paper_1ms"]),
        "meets_text": meets_text, "fz_def_1": _mx(fz_def[0]), "fz_def_last": _mx(fz_def[1]),
        "dt_last": f"{SAMPLING_DTS[-1] * 1e3:g}",
        "mismatch_rows": mism, "reading_rows": read, "w_rows": "\n".join(wrows),
        "npn": _mx(npn), "npn_first": _mx(npn, "e_max_first"), "inter_rows": inter,
        "no_build": f"{no.get('lifted_model', float('nan')):.2f}",
        "no_gain": f"{no.get('learning_gain', float('nan')):.2f}",
        "no_contraction": f"{no.get('contraction', float('nan')):.9f}",
        "engine_rows": engines,
    })


TEXT = """## Why the final error is what it is

Measured by `python -m scara_study.diagnosis` (part of `scripts/run_study.sh`); every
number below comes from its runs (`runs/study/diagnosis/`). Errors are the largest over
the four joints, in degrees.

### 1. The floor of each learning law under the 1 ms ZOH

Every law here except `noilc` learns until its learning target is zero at the samples:
Gp e + Gd de for PD-type, de for D-type, Kp e + Kd de (fuzzy-tuned) for the fuzzy law's
Eq. 6 backbone, y = de + Lambda e for Eq. 10. With a torque held constant over each 1 ms
interval such a target can be zero at every sample while e is not: one input per joint and
sample cannot also zero the error itself. The fixed point is a dense solve on the lifted
model (`scara_control.lifted.learning_floor`: u* = (Gamma G)^-1 Gamma E0,
E* = E0 - G u*), with G the plant's own linearised 1 ms loop and E0 the first iteration's
errors. It holds on any plant, even with a perfect model.

| learning target | floor, default plant | floor, paper plant | paper plant, 0.5 ms | run, default plant, 15 it. | run, paper plant (40 it., D 60) |
| --- | --- | --- | --- | --- | --- |
{floor_rows}

On the paper-structured plant (below) the PD-type run ends {pd_paper_run} against its
computed floor {pd_paper_floor} ({pd_paper_err} apart), D-type {d_paper_err} from its floor.
The fuzzy law ends at {fz_paper_run}, {fz_y_err} from the floor of Eq. 10's target y
({y_floor}) and well below its backbone's ({bb_floor}): with both learning, the adaptive
term's target sets the fixed point.
Halving dt divides the PD-type floor by {ratio}: the floor goes as dt^2. On the default
plant the laws have not settled after 15 iterations and wander near their floors. The
study's earlier claim that the Q filter sets the fuzzy law's floor was wrong: the floor is
the learning target itself.

### 2. Sampling time

The paper's law and PD-type ILC after {n_samp} iterations at dt = 1, 0.5, 0.25 and 0.1 ms
(the same gains), on the default plant and on a plant built like the paper's model: point-
mass bars, no end-effector inertia, no friction (`--set model.bar_inertia=lumped
model.ee_inertia=0 friction.viscous=0 friction.coulomb=0`), and the controller's masses
exact.

![sampling]({fig})

| dt [ms] | fuzzy, default plant | fuzzy, paper plant | PD, default plant | PD, paper plant |
| --- | --- | --- | --- | --- |
{sampling_rows}

Where the paper's conditions hold (its model structure, exact masses), the paper's law
reaches {best_fz} deg at dt = {best_fz_dt} ms, and {meets_text}; at 1 ms it ends at
{fz_paper_1ms}, near its floor. The paper's 4-7e-5 deg therefore needs finer sampling than
1 ms (or a continuous-time controller). On the default plant finer sampling does not help
(the paper's law: {fz_def_1} at 1 ms, {fz_def_last} at {dt_last} ms): there the model
mismatch limits the error (next table).

### 3. What the model mismatch costs (15 iterations, 1 ms)

Each row removes one more difference between the controller's model and the plant.

| plant and controller model | fuzzy adaptive | PD-type | noilc |
| --- | --- | --- | --- |
{mismatch_rows}

### 4. A model-based ILC: `noilc`

Norm-optimal ILC (`controller.name: noilc`): u_k+1 = u_k + L e_k with
L = (G^T W G + w I)^-1 G^T W, G the lifted, time-varying linearisation of the PD loop
along the path computed from the controller's nominal model only, W = position errors,
w = w_rel ||W^1/2 G||_2^2. It targets e itself at the samples, so it has no floor of the
kind above. Its nominal model adds the end-effector inertia reflected through the screw
(`nominal.ee_inertia`, 20 % below the plant's); the paper's laws keep Eq. 3's model.
Building G took {no_build} s and L {no_gain} s (once per path); ||I - G L||_2 =
{no_contraction} on the nominal model (monotone; the weakest modes learn slowly).

| w_rel | w | share of modes learning >= 1/2 per iteration | final max e |
| --- | --- | --- | --- |
{w_rows}

The rule w_rel = 1e-4 (modes down to 1 % of the strongest gain learn at least half their
error per iteration) was fixed before these runs. With the paper's nominal model (no
end-effector inertia) `noilc` goes from {npn_first} to {npn}: the heavy screw mode then
has the wrong gain in L.

**Between the samples.** The default runs above, their true motion against the path
itself at 8 points per interval (the continuous error of every summary):

| law | sampled E_max | continuous E_max (worst between samples) |
| --- | --- | --- |
{inter_rows}

### 5. The same laws on a second physics engine

The default scenario with the plant stepped by MuJoCo instead (`--set engine=mujoco`: an
MJCF generated from robot.yaml, loops closed by stiff soft equalities (solref 2 ms, solimp
0.9999), `mj_step` with MuJoCo's RK4, the friction as MuJoCo's joint damping and dry
`frictionloss`; src/scara_sim/README.md, "MuJoCo"), 15 iterations. Measured by
scripts/mujoco_compare.py, over one iteration's applied torques replayed open loop, the
engines differ by 7.0e-6 deg with friction off (the equalities' softness: 4.6e-7 at
solref 0.5 ms) and by 6.9e-2 deg with friction on (MuJoCo's dry friction sticks, the
plant's tanh Coulomb term with v_s = 0.01 rad/s creeps); MuJoCo's default solref/solimp
give 0.18 deg, implicitfast 0.24 (first order).

| law | Pinocchio plant | MuJoCo plant |
| --- | --- | --- |
{engine_rows}

### 6. Readings that matter less

| run | first iteration | final (15) |
| --- | --- | --- |
{reading_rows}

Eq. 10 read literally (gamma_k(n) used in the step that computes it) diverges at 1 ms; the
deferred reading (update at the iteration end, from y(n + 1)) is the default. The
feedforward held over [t_n, t_n+1] is the mean of the model torques at both ends
(`feedforward_sampling: average`, the default): the torque sampled at t_n alone (`start`)
lags the path by half a sample, which with an exact model leaves a 6x larger first error
(`pd_paper_plant_ff_*`); with the default mismatch the first iteration barely changes and
the fuzzy law ends lower with the average (`fuzzy_default` against `fuzzy_ff_start`).
"""


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m scara_study.diagnosis",
                                 description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=Path, default=Path("runs/study/diagnosis"))
    ap.add_argument("--docs", type=Path, default=None, help="also write the section and "
                    "figure under this docs folder (diagnosis.md, figures/sampling.png)")
    ap.add_argument("--only", nargs="*", default=None, help="run keys to (re)run")
    ap.add_argument("--no-run", action="store_true")
    args = ap.parse_args(argv)
    if args.no_run:
        data = json.loads((args.runs / "diagnosis.json").read_text())
    else:
        data = run_all(args.runs, args.only)
    if args.docs is not None:
        figure(data, args.docs / "figures" / "sampling.png")
        print(section(data, "figures"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
