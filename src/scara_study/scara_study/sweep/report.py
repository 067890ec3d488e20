"""Reports of a finished sweep folder, computed from results.parquet alone.

`law_stats` is the table (per law: points, failures, median / 90th percentile / worst of
the final iteration's E_max), `figures` draws the three figures, `write_report` writes
DIR/report.md + DIR/figures/, `study_section` renders the results page's "Across N
mismatch draws" section. E_max and E_rms of an iteration are the largest over the four
joints (deg); "final" is the point's last iteration. Failed points count as failures and
as a lost draw, never in the percentiles.
Size: the table, the figures and the two page sections read the same frame.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pyarrow.parquet as pq

from scara_common.files import atomic_write_text
from scara_control.metrics import SUMMARY_FILE
from scara_study.sweep.point import OK
from scara_study.sweep.store import METRICS, TABLE_FILE, SweepFolderError

REPORT_FILE = "report.md"
SWEEP_DOC = "sweeps.md"


@dataclass(frozen=True)
class LawStats:
    law: str
    points: int
    failures: int
    median: float  # deg, of the final E_max over the law's ok points (nan if none)
    p90: float
    worst: float
    wins: int  # draws (and grid points) where this law has the lowest final E_max


@dataclass
class Sweep:
    """The columns of a sweep table as numpy arrays, plus its summary.json."""

    cols: dict[str, np.ndarray]
    summary: dict[str, Any]

    @property
    def laws(self) -> list[str]:
        spec_laws = self.summary.get("spec", {}).get("laws", [])
        seen = list(dict.fromkeys(self.cols["law"].tolist()))
        return [lw for lw in spec_laws if lw in seen] + [lw for lw in seen if lw not in spec_laws]

    @property
    def parameters(self) -> list[str]:
        fixed = {"point", "law", "draw", "iteration", "status", "reason", "seconds", "worker"}
        return [c for c in self.cols if c not in fixed and not c.startswith(METRICS)]

    def final(self) -> dict[str, np.ndarray]:
        """One row per point: its last iteration."""
        point, it = self.cols["point"], self.cols["iteration"]
        order = np.lexsort((it, point))
        last = order[np.r_[point[order][1:] != point[order][:-1], True]]
        return {k: v[last] for k, v in self.cols.items()}


def load(folder: str | Path) -> Sweep:
    f = Path(folder)
    if not (f / TABLE_FILE).is_file():
        raise SweepFolderError(f"{f} has no {TABLE_FILE}; run the sweep first")
    table = pq.read_table(f / TABLE_FILE)
    cols = {n: table[n].to_numpy(zero_copy_only=False) for n in table.schema.names}
    try:
        summary = json.loads((f / SUMMARY_FILE).read_text())
    except (OSError, ValueError):
        summary = {}
    return Sweep(cols, summary)


def law_stats(sw: Sweep) -> list[LawStats]:
    fin = sw.final()
    ok = fin["status"] == OK
    wins = _wins(sw, fin)
    out = []
    for law in sw.laws:
        mine = fin["law"] == law
        vals = fin["e_max_deg"][mine & ok]
        stats = (np.median(vals), np.percentile(vals, 90), vals.max()) if vals.size else \
            (np.nan,) * 3
        out.append(LawStats(law, int(mine.sum()), int((mine & ~ok).sum()),
                            *(float(s) for s in stats), wins.get(law, 0)))
    return out


def _wins(sw: Sweep, fin: dict[str, np.ndarray]) -> dict[str, int]:
    """Per group of points that differ only in the law (a draw at one grid point): the law
    with the lowest final E_max among its ok points wins (ties: the earlier law)."""
    rank = {lw: i for i, lw in enumerate(sw.laws)}
    groups: dict[tuple[Any, ...], list[tuple[float, int, str]]] = {}
    for i in range(fin["point"].size):
        key = (fin["draw"][i],) + tuple(_key(fin[c][i]) for c in sw.parameters)
        if fin["status"][i] == OK:
            groups.setdefault(key, []).append((float(fin["e_max_deg"][i]),
                                               rank[fin["law"][i]], fin["law"][i]))
    out: dict[str, int] = {}
    for entries in groups.values():
        law = min(entries)[2]
        out[law] = out.get(law, 0) + 1
    return out


def _key(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


# -- figures -------------------------------------------------------------------------------
def _plt() -> Any:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def figures(sw: Sweep, fig_dir: Path, prefix: str = "sweep_") -> list[Path]:
    """final E_max per law (box, log), E_rms bands per iteration, an axis vs final E_max."""
    fig_dir.mkdir(parents=True, exist_ok=True)
    axis = axis_figure(sw, fig_dir, prefix)
    return [final_figure(sw, fig_dir, prefix), bands_figure(sw, fig_dir, prefix)] + (
        [axis] if axis is not None else [])


def final_figure(sw: Sweep, fig_dir: Path, prefix: str) -> Path:
    plt = _plt()
    fin = sw.final()
    ok = fin["status"] == OK
    laws = sw.laws
    fig, ax = plt.subplots(figsize=(7, 4))
    data = [fin["e_max_deg"][(fin["law"] == lw) & ok] for lw in laws]
    shown = [i for i, d in enumerate(data) if d.size]
    if shown:
        ax.boxplot([data[i] for i in shown], tick_labels=[laws[i] for i in shown],
                   whis=(10, 90))
        for j, i in enumerate(shown, 1):
            ax.plot(np.full(data[i].size, j) + np.linspace(-0.15, 0.15, data[i].size),
                    data[i], ".", alpha=0.35, color="C0")
    ax.set_yscale("log")
    ax.set_ylabel("final E_max, max over joints [deg]")
    ax.set_title(f"final iteration's E_max across {_groups(sw)} draws (whiskers 10-90 %)")
    return _save(fig, fig_dir / f"{prefix}final_emax.png")


def bands_figure(sw: Sweep, fig_dir: Path, prefix: str) -> Path:
    plt = _plt()
    fin = sw.final()
    ok = fin["status"] == OK
    laws = sw.laws
    fig, ax = plt.subplots(figsize=(7, 4))
    okpts = set(fin["point"][ok].tolist())
    rows_ok = np.isin(sw.cols["point"], list(okpts))
    for c, lw in enumerate(laws):
        sel = rows_ok & (sw.cols["law"] == lw)
        its = np.unique(sw.cols["iteration"][sel])
        if not its.size:
            continue
        band = np.array([np.percentile(sw.cols["e_rms_deg"][sel & (sw.cols["iteration"] == k)],
                                       (10, 50, 90)) for k in its])
        ax.fill_between(its, band[:, 0], band[:, 2], color=f"C{c}", alpha=0.2)
        ax.plot(its, band[:, 1], "o-", color=f"C{c}", label=lw, ms=3)
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_ylabel("E_rms, max over joints [deg]")
    ax.set_title("E_rms: median and 10-90 % band over the draws")
    ax.legend(fontsize=8)
    return _save(fig, fig_dir / f"{prefix}erms_bands.png")


def axis_figure(sw: Sweep, fig_dir: Path, prefix: str) -> Path | None:
    """Final E_max against the first numeric grid axis (else the first drawn parameter)."""
    axis = _axis(sw)
    if axis is None:
        return None
    plt = _plt()
    fin = sw.final()
    ok = fin["status"] == OK
    grid = axis in sw.summary.get("spec", {}).get("grid", {})
    fig, ax = plt.subplots(figsize=(7, 4))
    for c, lw in enumerate(sw.laws):
        sel = ok & (fin["law"] == lw)
        x, y = fin[axis][sel], fin["e_max_deg"][sel]
        ax.plot(x, y, "o", color=f"C{c}", alpha=0.5, ms=4, label=lw)
        if grid and x.size:  # the median over the other axes and draws, per value
            xs = np.unique(x)
            ax.plot(xs, [np.median(y[x == v]) for v in xs], "-", color=f"C{c}")
    if grid and sw.cols[axis].min() > 0 and sw.cols[axis].max() > 3 * sw.cols[axis].min():
        ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(axis)
    ax.set_ylabel("final E_max, max over joints [deg]")
    ax.set_title(f"final E_max against {axis}")
    ax.legend(fontsize=8)
    return _save(fig, fig_dir / f"{prefix}axis_{axis.replace('.', '_')}.png")


def _axis(sw: Sweep) -> str | None:
    """The first numeric grid axis, else the first numeric drawn parameter."""
    grid = list(sw.summary.get("spec", {}).get("grid", {}))
    names = [n for n in grid if n in sw.cols] + [n for n in sw.parameters if n not in grid]
    for n in names:
        if sw.cols[n].dtype.kind in "fi":
            return n
    return None


def _groups(sw: Sweep) -> int:
    fin = sw.final()
    return len({(d,) + tuple(_key(fin[c][i]) for c in sw.parameters)
                for i, d in enumerate(fin["draw"])})


# -- markdown ------------------------------------------------------------------------------
def _f(v: float) -> str:
    return "n/a" if not np.isfinite(v) else f"{v:.2e}"


def stats_table(stats: Sequence[LawStats], ranked: bool = False) -> str:
    order = sorted(stats, key=lambda s: (np.nan_to_num(s.median, nan=np.inf),
                                         np.nan_to_num(s.p90, nan=np.inf))) if ranked \
        else list(stats)
    head = (["rank"] if ranked else []) + ["law", "points", "failures", "median [deg]",
                                           "p90 [deg]", "worst [deg]", "wins"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r, s in enumerate(order, 1):
        cells = ([str(r)] if ranked else []) + [f"`{s.law}`", str(s.points), str(s.failures),
                                                _f(s.median), _f(s.p90), _f(s.worst),
                                                str(s.wins)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _spec_lines(sw: Sweep) -> list[str]:
    spec = sw.summary.get("spec", {})
    out = [f"- laws: {', '.join(f'`{lw}`' for lw in spec.get('laws', sw.laws))}; "
           f"{spec.get('iterations', int(sw.cols['iteration'].max()))} iterations per point"]
    for name, axis in spec.get("grid", {}).items():
        out.append(f"- grid axis `{name}`: {', '.join(str(v) for v in axis)}")
    draws = spec.get("draws")
    if draws:
        dist = "; ".join(f"`{n}` ~ " + _dist(d) for n, d in draws["parameters"].items())
        out.append(f"- {draws['count']} draws (seed {draws['seed']}): {dist}")
    for name, v in spec.get("set", {}).items():
        out.append(f"- fixed: `{name}` = {v}")
    return out


def _dist(d: dict[str, Any]) -> str:
    kind = "uniform" if "uniform" in d else "normal"
    a, b = d[kind]
    s = f"U({a:g}, {b:g})" if kind == "uniform" else f"N({a:g}, {b:g}^2)"
    return s + (f" x `{d['times']}`" if d.get("times") else "")


def _timing(sw: Sweep) -> str:
    """The last call into the folder that ran points: wall time against the issue's bound
    2 x (sum of the points' run times) / workers."""
    calls = [c for c in sw.summary.get("calls", []) if c.get("points_run")]
    if not calls:
        return ""
    c = calls[-1]
    total, w = c["point_seconds_sum"], max(int(c.get("workers") or 1), 1)
    bound = 2 * total / w
    when = str(c.get("started", ""))[:10]  # the date and machine of the measurement
    where = f", {c['machine']}" if c.get("machine") else ""
    return (f"Run time{f' ({when}{where})' if when else ''}: {c['points_run']} of {sw.summary.get('points_total', '?')} points on "
            f"{w} worker(s) ({c.get('scheduler')}) in {c['wall_seconds']:.1f} s wall, "
            f"cluster start {c['cluster_seconds']:.1f} s included; the points themselves "
            f"took {total:.1f} s in all, so the bound 2 x {total:.1f} / {w} is {bound:.1f} s "
            f"(wall / bound = {c['wall_seconds'] / bound:.2f})" + _load(c) + ".")


def _load(call: dict[str, Any]) -> str:
    load = call.get("loadavg_1min") or []
    if len(load) != 2 or None in load:
        return ""
    return f"; 1-minute load average {load[0]:.1f} at the start, {load[1]:.1f} at the end"


def _failures(sw: Sweep, limit: int = 10) -> list[str]:
    fin = sw.final()
    bad = np.flatnonzero(fin["status"] != OK)
    out = [f"- `{fin['point'][i]}` (`{fin['law'][i]}`, draw {fin['draw'][i]}): "
           f"{fin['status'][i]}: {fin['reason'][i]}" for i in bad[:limit]]
    if bad.size > limit:
        out.append(f"- ... and {bad.size - limit} more (column `reason` of {TABLE_FILE})")
    return out


def write_report(folder: str | Path) -> Path:
    """DIR/report.md and DIR/figures/*.png from DIR/results.parquet."""
    f = Path(folder)
    sw = load(f)
    figs = figures(sw, f / "figures")
    stats = law_stats(sw)
    lines = [f"# Sweep report: {f.name}", "", "Generated by `python -m scara_study.sweep "
             "report` from `results.parquet`; final = last iteration, E_max = max over "
             "joints, in degrees.", "", *_spec_lines(sw), "", stats_table(stats), ""]
    t = _timing(sw)
    if t:
        lines += [t, ""]
    fails = _failures(sw)
    if fails:
        lines += ["Failed points:", "", *fails, ""]
    lines += [f"![{p.stem}](figures/{p.name})" for p in figs]
    return atomic_write_text(f / REPORT_FILE, "\n".join(lines) + "\n")


def study_section(folder: str | Path, fig_dir: Path, fig_rel: str,
                  prefix: str = "sweep_mismatch_") -> str:
    """The results page's section "Across N mismatch draws" (markdown), figures into
    fig_dir (linked as fig_rel/NAME)."""
    sw = load(folder)
    stats = law_stats(sw)
    figs = figures(sw, fig_dir, prefix)
    n = _groups(sw)
    ranked = sorted(stats, key=lambda s: (np.nan_to_num(s.median, nan=np.inf),
                                          np.nan_to_num(s.p90, nan=np.inf)))
    best = ranked[0]
    by_p90 = min(stats, key=lambda s: np.nan_to_num(s.p90, nan=np.inf))
    most = max(stats, key=lambda s: s.wins)
    lines = [f"## Across {n} mismatch draws", "",
             "Each draw gives the controller another nominal model; the plant stays the "
             "true robot. Every law runs on the same draws, so each draw is a paired "
             "comparison. Numbers come from the sweep's `results.parquet` (generated by "
             "`python -m scara_study.sweep study`).", "", *_spec_lines(sw), "",
             stats_table(stats, ranked=True), "",
             f"By median final E_max the best law is `{best.law}` ({_f(best.median)} deg); by "
             f"90th percentile `{by_p90.law}` ({_f(by_p90.p90)} deg). `{most.law}` has the "
             f"lowest final E_max in {most.wins} of {n} draws. Failures (diverged, refused "
             f"or unstable) are counted, not ranked.", ""]
    t = _timing(sw)
    if t:
        lines += [t, ""]
    lines += [f"![{p.stem}]({fig_rel}/{p.name})" for p in figs]
    return "\n".join(lines) + "\n"


def grid_section(folder: str | Path, fig_dir: Path, fig_rel: str,
                 prefix: str = "sweep_grid_") -> str:
    """A results-page section for a grid sweep: final E_max per law and value of its first
    numeric grid axis (median over any other axes and draws), and the axis figure."""
    sw = load(folder)
    axis = _axis(sw)
    if axis is None or axis not in sw.summary.get("spec", {}).get("grid", {}):
        raise SweepFolderError(f"{folder}: no numeric grid axis to report")
    fin = sw.final()
    ok = fin["status"] == OK
    values = np.unique(fin[axis])
    title = AXIS_TITLES.get(axis, f"Against {axis}")
    head = ["law"] + [f"`{axis}` = {v:g}" for v in values]
    lines = [f"## {title}", "",
             f"Final iteration's E_max (largest over the joints, deg) for each value of "
             f"`{axis}`; numbers from the sweep's `results.parquet` (generated by `python -m "
             f"scara_study.sweep study`). A failed point shows its status.", "",
             *_spec_lines(sw), "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for law in sw.laws:
        cells = [f"`{law}`"]
        for v in values:
            sel = (fin["law"] == law) & (fin[axis] == v)
            good = fin["e_max_deg"][sel & ok]
            cells.append(_f(float(np.median(good))) if good.size == sel.sum() and good.size
                         else ", ".join(sorted(set(fin["status"][sel & ~ok].tolist()))))
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    t = _timing(sw)
    if t:
        lines += [t, ""]
    fig_dir.mkdir(parents=True, exist_ok=True)
    fig = axis_figure(sw, fig_dir, prefix)
    lines += [f"![{fig.stem}]({fig_rel}/{fig.name})"] if fig is not None else []
    return "\n".join(lines) + "\n"


AXIS_TITLES = {"path.dt": "Sampling time"}
GENERATED = "<!-- generated below by `python -m scara_study.sweep study`; edit above -->"


def write_study_doc(folders: Sequence[str | Path], docs: Path) -> Path:
    """docs/sweeps.md: its hand-written part (above the GENERATED marker) kept, then one
    section per sweep folder (draws: "Across N mismatch draws"; a grid only: its axis),
    figures in docs/figures."""
    doc = docs / SWEEP_DOC
    head = "# Sweeps\n\n"
    if doc.is_file():  # keep what is above the marker (all of it before the first run)
        head = doc.read_text().split(GENERATED)[0]
    body = []
    for f in folders:
        draws = load(f).summary.get("spec", {}).get("draws")
        body.append(study_section(f, docs / "figures", "figures") if draws else
                    grid_section(f, docs / "figures", "figures"))
    return atomic_write_text(doc, head + GENERATED + "\n\n" + "\n".join(body))
