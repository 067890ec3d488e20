"""Command line of the sweeps (docs/sweeps.md):

    python -m scara_study.sweep SPEC.yaml --out DIR [--workers N] [--scheduler ADDR]
    python -m scara_study.sweep SPEC.yaml --out DIR --engine ros --cells 41,42
                                          # the points as goals on cells it starts
    python -m scara_study.sweep report DIR           # DIR/report.md + DIR/figures/
    python -m scara_study.sweep study DIR [DIR ...] --docs docs
                                          # docs/sweeps.md (one section per folder)

Re-running a spec into its folder skips the finished points. Exit status: 0 done (failed
points included, they are results), 2 refused spec or folder, 3 the folder could not be
written (disk full; summary.json says failed), 4 a cell of --cells could not be started,
130 interrupted.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import Sequence

from scara_study.sweep.report import write_report, write_study_doc
from scara_study.sweep.ros_engine import CellStartError, parse_cells
from scara_study.sweep.runner import run_sweep
from scara_study.sweep.spec import load_spec
from scara_study.sweep.store import SweepWriteError

WRITE_FAILED = 3  # exit status: a file of the sweep folder could not be written
CELLS_FAILED = 4  # exit status: a cell of --cells could not be started


def _run(argv: Sequence[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m scara_study.sweep", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec", type=Path, help="sweep spec (YAML), e.g. params/sweeps/smoke.yaml")
    ap.add_argument("--out", type=Path, required=True, help="sweep folder (resumed if it "
                    "holds this spec's results)")
    ap.add_argument("--workers", type=int, default=None,
                    help="local worker processes (default: one per core; 0: no Dask, run "
                    "in this process)")
    ap.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                    help="run on an existing Dask cluster instead of a local one")
    ap.add_argument("--engine", choices=("batch", "ros"), default="batch",
                    help="batch: the batch engine on Dask (default); ros: each point a goal "
                    "of /coordinator/run_experiment on the cells of --cells")
    ap.add_argument("--cells", default="", metavar="41,42",
                    help="--engine ros: ROS_DOMAIN_IDs, one cell each, started (and stopped) "
                    "by the sweep with start_cell.sh")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--report", action="store_true", help="write report.md afterwards")
    args = ap.parse_args(argv)
    if args.workers is not None and args.workers < 0:
        ap.error("--workers must be 0 or more")
    try:
        spec = load_spec(args.spec)
        cells = parse_cells(args.cells) if args.engine == "ros" else []
        out = run_sweep(spec, args.out, args.workers, args.scheduler, not args.no_progress,
                        args.engine, cells)
    except CellStartError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return CELLS_FAILED
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except SweepWriteError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return WRITE_FAILED
    except KeyboardInterrupt:
        print(f"interrupted; finished points are kept in {args.out} (re-run to resume)",
              file=sys.stderr)
        return 130
    c = out.counts
    print(f"{out.points} points: {c['ok']} ok, {c['failed']} failed, {c['error']} error; "
          f"{out.skipped} were done before, {out.ran} run now in {out.wall_seconds:.1f} s "
          f"on {out.workers} worker(s) (cluster up {out.cluster_seconds:.1f} s); {args.out}")
    if args.report:
        print(f"wrote {write_report(args.out)}")
    return 0


def _report(argv: Sequence[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m scara_study.sweep report")
    ap.add_argument("folder", type=Path)
    args = ap.parse_args(argv)
    try:
        print(f"wrote {write_report(args.folder)}")
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def _study(argv: Sequence[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m scara_study.sweep study")
    ap.add_argument("folders", type=Path, nargs="+", help="finished sweep folders")
    ap.add_argument("--docs", type=Path, default=Path("docs"))
    args = ap.parse_args(argv)
    try:
        print(f"wrote {write_study_doc(args.folders, args.docs)}")
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "report":
        return _report(argv[1:])
    if argv and argv[0] == "study":
        return _study(argv[1:])
    # a shell's background job starts with SIGINT ignored; SIGTERM stops like Ctrl-C
    old = {s: signal.signal(s, signal.default_int_handler)
           for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _run(argv)
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


if __name__ == "__main__":
    sys.exit(main())
