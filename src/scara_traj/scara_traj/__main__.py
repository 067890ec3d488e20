"""python -m scara_traj: build the pick-path reference, print its figures, write the PNG."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from scara_sim.kinematics import Kinematics
from scara_common.paths import source_root
from scara_sim.params import load_robot_params
from scara_traj.path import PathError, load_path_config, make_reference
from scara_traj.report import format_report, plot_reference, report_dict


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m scara_traj", description=__doc__)
    ap.add_argument("--params", type=Path, default=None,
                    help="trajectory params file (default params/trajectory.yaml)")
    ap.add_argument("--robot", type=Path, default=None,
                    help="robot params file (default params/robot.yaml)")
    ap.add_argument("--figure", type=Path, default=(source_root() or Path.cwd()) / "docs/figures/pick_path.png",
                    help="PNG to write (default docs/figures/pick_path.png)")
    ap.add_argument("--no-figure", action="store_true", help="skip the PNG")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures as JSON")
    args = ap.parse_args(argv)
    try:
        ref = make_reference(load_path_config(args.params),
                             Kinematics(load_robot_params(args.robot)))
    except (PathError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(format_report(ref.report))
    if not args.no_figure:
        print(f"figure                  {plot_reference(ref, args.figure)}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report_dict(ref.report), indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
