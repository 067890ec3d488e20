#!/usr/bin/env python3
"""Fault drill of the ROS cell (docs/ros.md, "Faults"): run each fault a user can meet,
through the user's own scripts, and print what they see, the exit code and what is left.

    scripts/fault_drill.sh [--runs 20] [--json FILE]

Each case runs on a ROS domain of its own, leased from SCARA_TEST_DOMAINS (default 40-99;
scara_cell.domain_leases: none another test, drill or benchmark holds, none with a
participant on this machine or its ROS graph) and freed after the case. It needs the workspace
built (scripts/setup.sh); the disk-full case needs root (it mounts a 1 MiB tmpfs) and is
skipped otherwise. With `ros2` on PATH the nodes start through `ros2 run`, as for a user;
pass --ros2-double to use the test double tests/bin/ros2 instead.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from scara_cell.processes import PACKAGES
from scara_common.bench_stamp import bench_stamp

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "scripts"
NODES = ("plant", "trajectory", "controller", "coordinator")


def shm_count() -> int:
    return sum(1 for p in Path("/dev/shm").iterdir() if p.name.startswith("fastrtps_"))


def leftovers(marker: str) -> list[str]:
    ps = subprocess.run(["ps", "-eo", "stat=,pid=,args="], capture_output=True,
                        text=True).stdout
    return [ln.strip() for ln in ps.splitlines() if marker in ln and "ps -eo" not in ln
            and not ln.lstrip().startswith("Z")]


class Drill:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.domain = -1
        self.lease: Any = None
        self.work = Path(tempfile.mkdtemp(prefix="scara fault drill "))  # a space on purpose
        self.rows: list[dict[str, Any]] = []
        self.env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                        PYTHONUNBUFFERED="1")
        if args.ros2_double:
            self.env["PATH"] = f"{ROOT / 'tests' / 'bin'}{os.pathsep}{self.env['PATH']}"
        self.ros2 = shutil.which("ros2", path=self.env["PATH"]) or ""

    def next_domain(self) -> dict[str, str]:
        """A fresh leased domain (the previous case's is freed)."""
        from scara_cell.domain_leases import lease_domain

        self.free_domain()
        self.lease = lease_domain(graph_wait=1.5)
        self.domain = self.lease.domain
        return dict(self.env, ROS_DOMAIN_ID=str(self.domain))

    def free_domain(self) -> None:
        if self.lease is not None:
            self.lease.release()
            self.lease = None

    def out(self, name: str) -> Path:
        return self.work / name

    def row(self, case: str, command: str, rc: int | None, seen: str, left: str,
            seconds: float, **extra: Any) -> None:
        r = {"case": case, "command": command, "exit": rc, "user_sees": seen.strip(),
             "left": left, "seconds": round(seconds, 2), **extra}
        self.rows.append(r)
        print(f"[fault_drill] {case}: exit {rc}, {seconds:.2f} s: {r['user_sees'][:150]}",
              file=sys.stderr, flush=True)

    def run(self, *argv: str, env: dict[str, str], timeout: float = 300
            ) -> tuple[subprocess.CompletedProcess, float]:
        t0 = time.monotonic()
        res = subprocess.run([str(SCRIPTS / argv[0]), *argv[1:]], env=env, text=True,
                             capture_output=True, timeout=timeout)
        return res, time.monotonic() - t0

    @staticmethod
    def last_error(res: subprocess.CompletedProcess) -> str:
        lines = [ln for ln in (res.stderr + res.stdout).splitlines()
                 if "error" in ln or "refused" in ln or "killed" in ln or " exit " in ln]
        return lines[-1] if lines else (res.stderr.strip().splitlines() or [""])[-1]

    def left_on_disk(self, out: Path) -> str:
        if not out.exists():
            return "nothing (no run folder)"
        try:
            doc = json.loads((out / "summary.json").read_text())
        except (OSError, ValueError):
            doc = {}
        bags = sorted(b.name for b in (out / "bags").iterdir() if not b.name.startswith(".")) \
            if (out / "bags").is_dir() else []
        partial = list((out / "bags" / ".partial").glob("*")) if (out / "bags").is_dir() else []
        procs = leftovers(str(out))
        status = doc.get("status", "no summary")
        return (f"summary {status}, {len(doc.get('iterations', []))} iterations, "
                f"{len(bags)} bags" + (f", {len(partial)} partial" if partial else "")
                + f"; {len(procs)} processes")

    # -- cases ----------------------------------------------------------------------
    def back_to_back(self) -> None:
        env = self.next_domain()
        results, shm, left, rcs, secs = [], [shm_count()], 0, [], []
        for k in range(1, self.args.runs + 1):
            out = self.out(f"b2b {k:02d}")
            res, dt = self.run("run_experiment.sh", "--iterations", "2", "--out", str(out),
                               env=env)
            rcs.append(res.returncode)
            secs.append(dt)
            shm.append(shm_count())
            left += len(leftovers(str(out)))
            if res.returncode == 0:
                doc = json.loads((out / "summary.json").read_text())
                results.append(json.dumps([it["e_max_deg"] for it in doc["iterations"]]))
            print(f"[fault_drill] back-to-back run {k}/{self.args.runs}: exit "
                  f"{res.returncode}, {dt:.1f} s, /dev/shm {shm[-1]}", file=sys.stderr,
                  flush=True)
        same = len(set(results)) == 1 and len(results) == self.args.runs
        self.row(f"{self.args.runs} back-to-back runs, one domain",
                 "run_experiment.sh --iterations 2 (x%d)" % self.args.runs,
                 max(rcs), "identical errors in every run" if same else
                 f"{len(set(results))} different results", f"{left} processes; /dev/shm "
                 f"fastrtps_* {shm[0]} before, {shm[-1]} after (min {min(shm)}, max "
                 f"{max(shm)})", sum(secs) / len(secs), identical=same, shm=shm)

    @staticmethod
    def start_until(out: Path, env: dict[str, str], k: int) -> subprocess.Popen:
        """A 20-iteration run in its own process group, once iteration k has been printed."""
        p = subprocess.Popen([str(SCRIPTS / "run_experiment.sh"), "--iterations", "20",
                              "--out", str(out)], env=env, text=True, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, start_new_session=True)
        for line in p.stdout or ():
            if line.startswith(f"iteration {k:2d}/"):
                break
        return p

    def ctrl_c(self, ros2: bool) -> None:
        env = self.next_domain()
        if not ros2:
            env["PATH"] = os.pathsep.join(p for p in env["PATH"].split(os.pathsep)
                                          if not (Path(p) / "ros2").exists())
        out = self.out(f"ctrl-c {'ros2' if ros2 else 'plain'}")
        p = self.start_until(out, env, 3)
        t0 = time.monotonic()
        os.killpg(p.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        text = p.communicate(timeout=60)[0]
        dt = time.monotonic() - t0
        seen = [ln for ln in text.splitlines() if "kept in" in ln]
        how = f"`ros2 run` ({self.ros2})" if ros2 else "installed executables"
        self.row(f"Ctrl-C mid-run, nodes via {how}", "run_experiment.sh --iterations 20, "
                 "Ctrl-C in iteration 4", p.returncode, seen[0] if seen else text[-200:],
                 self.left_on_disk(out), dt)

    def kill9(self, node: str) -> None:
        env = self.next_domain()
        out = self.out(f"kill9 {node}")
        p = self.start_until(out, env, 2)
        pids = subprocess.run(["pgrep", "-f", f"lib/{PACKAGES[node]}/{node} "],
                              capture_output=True,
                              text=True).stdout.split()
        mine = [int(x) for x in pids if str(out) in Path(f"/proc/{x}/cmdline").read_text(
            errors="replace").replace("\0", " ")]
        t0 = time.monotonic()
        for pid in mine:
            os.kill(pid, signal.SIGKILL)
        text = p.communicate(timeout=120)[0]
        dt = time.monotonic() - t0
        seen = [ln for ln in text.splitlines() if "killed" in ln or "error" in ln]
        self.row(f"kill -9 of /{node} mid-run", f"kill -9 <{node} pid> in iteration 3",
                 p.returncode, seen[0] if seen else text[-200:], self.left_on_disk(out), dt)

    def second_cell(self) -> None:
        env = self.next_domain()
        res, _ = self.run("start_cell.sh", env=env)
        if res.returncode != 0:
            self.row("second cell", "start_cell.sh", res.returncode, res.stderr, "", 0)
            return
        try:
            out = self.out("second cell")
            run, dt = self.run("run_experiment.sh", "--iterations", "1", "--out", str(out),
                               env=env)
            self.row("a run beside a started cell", "start_cell.sh; run_experiment.sh",
                     run.returncode, self.last_error(run), self.left_on_disk(out), dt)
            again, dt = self.run("start_cell.sh", env=env)
            self.row("a second start_cell.sh", "start_cell.sh; start_cell.sh",
                     again.returncode, self.last_error(again), "the first cell runs on", dt)
        finally:
            stop, dt = self.run("stop_cell.sh", env=env)
            self.row("stop_cell.sh", "stop_cell.sh", stop.returncode, stop.stdout,
                     f"{len(leftovers('cell_' + str(self.domain) + '/'))} processes", dt)

    def foreign_publisher(self) -> None:
        env = self.next_domain()
        code = ("import rclpy, time\nfrom rclpy.signals import SignalHandlerOptions\n"
                "from sensor_msgs.msg import JointState\n"
                "from scara_common.ros_io import STREAM_QOS\n"
                "rclpy.init(signal_handler_options=SignalHandlerOptions.NO)\n"
                "n = rclpy.create_node('intruder')\n"
                "p = n.create_publisher(JointState, 'joint_torque_cmd', STREAM_QOS)\n"
                "end = time.monotonic() + float(__import__('sys').argv[1])\n"
                "while time.monotonic() < end:\n"
                "    p.publish(JointState(effort=[0.0] * 4)); time.sleep(0.01)\n")
        for when in ("before", "during"):
            out = self.out(f"foreign {when}")
            if when == "before":
                pub = subprocess.Popen([sys.executable, "-c", code, "60"], env=env)
                time.sleep(2.0)
                res, dt = self.run("run_experiment.sh", "--iterations", "3", "--out",
                                   str(out), env=env)
            else:
                p = subprocess.Popen([str(SCRIPTS / "run_experiment.sh"), "--iterations",
                                      "20", "--out", str(out)], env=env, text=True,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
                for line in p.stdout or ():
                    if line.startswith("iteration  1/"):
                        break
                pub = subprocess.Popen([sys.executable, "-c", code, "60"], env=env)
                t0 = time.monotonic()
                text = p.communicate(timeout=120)[0]
                dt = time.monotonic() - t0
                res = subprocess.CompletedProcess(p.args, p.returncode, text, "")
            pub.kill()
            pub.wait()
            self.row(f"foreign /joint_torque_cmd publisher {when} the run",
                     "a node publishing JointState(effort=[0,0,0,0]) at 100 Hz",
                     res.returncode, self.last_error(res), self.left_on_disk(out), dt)

    def bad_params(self) -> None:
        for node, sets in (("plant", ["--set", "friction.viscous=-1.0"]),
                           ("trajectory", ["--set", "path.travel=2.0"]),
                           ("controller", ["--set", "fuzzy.kp_max=-600.0"]),
                           ("coordinator", ["--set", "run_timeout=-1.0"])):
            env = self.next_domain()
            out = self.out(f"bad {node}")
            res, dt = self.run("run_experiment.sh", "--iterations", "1", "--out", str(out),
                               *sets, env=env)
            self.row(f"bad parameter of /{node}", "run_experiment.sh " + " ".join(sets),
                     res.returncode, self.last_error(res), self.left_on_disk(out), dt)

    def disk_full(self) -> None:
        if os.geteuid() != 0:
            self.row("disk full", "(needs root for a small tmpfs)", None, "skipped", "", 0)
            return
        mnt = self.out("small disk")
        mnt.mkdir()
        subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)],
                       check=True)
        try:
            out = mnt / "run"
            res, dt = self.run("run_experiment.sh", "--iterations", "15", "--out", str(out),
                               env=self.next_domain())
            left = self.left_on_disk(out)
            try:
                json.loads((out / "summary.json").read_text())
                left += "; summary.json readable"
            except (OSError, ValueError) as exc:
                left += f"; summary.json unreadable ({exc})"
            self.row("disk full (1 MiB tmpfs)", "run_experiment.sh --out <1 MiB disk>",
                     res.returncode, self.last_error(res), left, dt)
        finally:
            subprocess.run(["umount", str(mnt)], check=False)

    def truncated_bag(self) -> None:
        src = next(iter(sorted(self.work.glob("b2b 01/bags/iteration_01"))), None)
        if src is None:
            return
        bag = self.out("truncated") / "iteration_01"
        shutil.copytree(src, bag)
        mcap = bag / "iteration_01.mcap"
        mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
        res, dt = self.run("replay.sh", str(bag), env=self.next_domain())
        self.row("truncated bag", "replay.sh <bag cut to half>", res.returncode,
                 self.last_error(res), "nothing started", dt)
        good, dt = self.run("replay.sh", str(src), "--rate", "4", env=self.next_domain())
        self.row("replay of a good bag", "replay.sh <bag> --rate 4", good.returncode,
                 (good.stdout + good.stderr).strip().splitlines()[-1] if good.stdout or
                 good.stderr else "", f"{len(leftovers(str(src)))} processes", dt)


def markdown(rows: list[dict[str, Any]]) -> str:
    out = ["| case | command | what the user sees | exit | left behind | s |",
           "|---|---|---|---|---|---|"]
    for r in rows:
        seen = r["user_sees"].replace("|", "\\|").replace("\n", " ")[:220]
        out.append(f"| {r['case']} | `{r['command']}` | {seen} | {r['exit']} | {r['left']} "
                   f"| {r['seconds']:.1f} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=20, help="back-to-back runs")
    ap.add_argument("--json", type=Path, help="also write the rows as JSON")
    ap.add_argument("--ros2-double", action="store_true", help="tests/bin/ros2 on PATH")
    ap.add_argument("--only", nargs="*", help="cases to run (default: all)")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error("--runs must be at least 1")
    d = Drill(args)
    cases = {"back_to_back": d.back_to_back,
             "ctrl_c": lambda: (d.ctrl_c(True) if d.ros2 else None, d.ctrl_c(False)),
             "kill9": lambda: [d.kill9(n) for n in NODES], "second_cell": d.second_cell,
             "foreign": d.foreign_publisher, "bad_params": d.bad_params,
             "disk_full": d.disk_full, "truncated_bag": d.truncated_bag}
    try:
        for name, case in cases.items():
            if not args.only or name in args.only:
                case()
    except KeyboardInterrupt:
        print("[fault_drill] interrupted: the table so far", file=sys.stderr)
    finally:
        d.free_domain()
        stamp = bench_stamp()
        print(markdown(d.rows))
        print(f"\nMeasured by scripts/fault_drill.sh on {stamp['date'][:10]}, {stamp['machine']}.")
        if args.json:
            args.json.write_text(json.dumps({**stamp, "rows": d.rows}, indent=2) + "\n")
        shutil.rmtree(d.work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
