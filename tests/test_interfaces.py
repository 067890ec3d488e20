"""The interface package src/scara_interfaces (ament_cmake + rosidl, scripts/build_ws.sh):
in the ament index of the sourced workspace, importable where the scripts and their nodes
run, every message keeping its fields through CDR, and AMENT_PREFIX_PATH naming the wheels'
prefix too (std_srvs & co, for ament_index and `ros2 interface show`).

The checks run in child processes with the environment of a sourced workspace: the
generated type support is found through LD_LIBRARY_PATH, which must be set at start."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ros_helpers import INSTALL, REPO, exe, new_domain, ros_env  # noqa: E402

PKG = REPO / "src" / "scara_interfaces"
VENV_PY = REPO / ".venv" / "bin" / "python"


def _run(code: str, env: dict[str, str], python: str = str(VENV_PY)) -> dict:
    """Runs `code` (which prints one JSON line last) in a child; its parsed output."""
    out = subprocess.run([python, "-c", textwrap.dedent(code)], env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def env() -> dict[str, str]:
    return ros_env(new_domain())


def _source_interfaces() -> list[str]:
    """The interface files of the package's source tree, as the index names them."""
    return sorted(f"{d}/{p.name}" for d in ("msg", "srv", "action")
                  for p in (PKG / d).glob(f"*.{d}") if (PKG / d).is_dir())


def test_package_is_in_the_ament_index_with_its_interfaces(env):
    got = _run("""
        import json
        from ament_index_python import get_resource
        from ament_index_python.packages import get_package_prefix
        content, _ = get_resource("rosidl_interfaces", "scara_interfaces")
        print(json.dumps({"prefix": get_package_prefix("scara_interfaces"),
                          "files": sorted(content.split())}))
    """, env)
    assert Path(got["prefix"]) == INSTALL / "scara_interfaces"
    listed = sorted(f for f in got["files"] if not f.endswith(".idl"))
    assert listed == _source_interfaces()
    assert len(listed) == 10  # 6 msg + 3 srv + 1 action
    assert {f[:-4] for f in got["files"] if f.endswith(".idl")} == \
        {f.rsplit(".", 1)[0] for f in listed}  # each one through rosidl_adapter


def test_ament_prefix_path_finds_the_wheels_packages(env):
    """std_srvs and the other wheels live in .venv/share/ament_index: the sourced workspace
    names that prefix (scara_interfaces' environment hook), not only its own packages."""
    got = _run("""
        import json, sys
        from ament_index_python.packages import get_package_prefix
        print(json.dumps({p: get_package_prefix(p) for p in
                          ("std_srvs", "std_msgs", "action_msgs", "scara_interfaces",
                           "scara_common")} | {"sys_prefix": sys.prefix}))
    """, env)
    venv = os.path.realpath(got.pop("sys_prefix"))
    for pkg in ("std_srvs", "std_msgs", "action_msgs"):
        assert os.path.realpath(got[pkg]) == venv, pkg
    assert Path(got["scara_common"]) == INSTALL / "scara_common"
    assert str(REPO / ".venv") in env["AMENT_PREFIX_PATH"].split(os.pathsep)


IMPORTS = """
    import json
    from scara_interfaces.action import RunExperiment
    from scara_interfaces.msg import (IterationErrors, LearningEvent, RunReport, RunStart,
                                      TimeStats, TimingReport)
    print(json.dumps({"goal": sorted(RunExperiment.Goal.get_fields_and_field_types())}))
"""


def test_types_import_where_the_scripts_run():
    """The scripts' own set-up (scripts/lib.sh ensure_built) and its python."""
    out = subprocess.run(
        ["bash", "-c", f"source '{REPO}/scripts/lib.sh' && ensure_built && "
                       f"\"$PY\" -c '{textwrap.dedent(IMPORTS)}'"],
        capture_output=True, text=True, timeout=120,
        env={k: v for k, v in os.environ.items()
             if k not in ("AMENT_PREFIX_PATH", "LD_LIBRARY_PATH", "PYTHONPATH")})
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stderr == ""  # built already: build_ws.sh is a no-op
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["goal"] == ["controller", "iterations", "out_dir", "overrides"]


def test_types_import_in_a_nodes_interpreter(env):
    """The interpreter of an installed node executable (its #! line), in the nodes' env."""
    shebang = Path(exe("scara_sim", "plant")).read_text().splitlines()[0]
    assert shebang.startswith("#!")
    got = _run(IMPORTS, env, python=shebang[2:].strip())
    assert "overrides" in got["goal"]


ROUND_TRIP = """
    import json, math
    from rclpy.serialization import deserialize_message, serialize_message
    from scara_interfaces.action import RunExperiment
    from scara_interfaces.msg import (IterationErrors, LearningEvent, RunReport, RunStart,
                                      TimeStats, TimingReport)

    def errors(k):
        e = IterationErrors(iteration=k, true_motion=True, dense_points=8,
                            e_max_deg=[1.5, 2.5, -3.5, 4e-9], e_ave_deg=[0.1, 0.2, 0.3, 0.4],
                            e_rms_deg=[1, 2, 3, 4], ev_max_deg_s=[9, 8, 7, 6],
                            e_true_max_deg=[1e300, 0, 1, 2], e_true_rms_deg=[5, 6, 7, 8],
                            e_cont_max_deg=[2, 3, 4, 5], e_cont_rms_deg=[0.5, 1.5, 2.5, 3.5])
        e.header.stamp.sec, e.header.stamp.nanosec = 12, 345
        e.header.frame_id = f"s-{k}"
        return e

    ts = TimeStats(mean=1.25, p50=1.0, p99=7.5, max=9.0)
    msgs = [
        ts, errors(3),
        LearningEvent(iteration=4, action="rollback", reason="score rose", w=0.5,
                      w_rel=math.nan, to_iteration=2),
        TimingReport(run_id="s-1", period_us=ts, jitter_us=TimeStats(p99=3.0),
                     compute_us=TimeStats(max=40.0), late_periods=2,
                     learning_events=[LearningEvent(iteration=1, action="average")] * 2,
                     diverged="", path_refused=["a copy", "another path"]),
        RunStart(iteration=7, run_id="s-7", start_ns=-(2 ** 62), dt_ns=1_000_000),
        RunReport(mode="realtime", run_id="s-7", finished=True, wall_s=0.75, refused=1,
                  stray=2, aborted="", path_refused=["x"], steps=1000, late_steps=3,
                  tick_lateness_us=ts, samples=2, dense_points=3,
                  x=[float(i) for i in range(16)], x_dense=[0.5 * i for i in range(16)]),
        RunExperiment.Goal(controller="fuzzy_pd_ilc", iterations=10,
                           overrides=["plant.mode=realtime", "a.b=[1, 2]"], out_dir="/tmp/r"),
        RunExperiment.Feedback(iteration=2, iterations=10, errors=errors(2), wall_s=0.4,
                               plant_mode="lockstep", law_p50_us=12.0, period_p50_us=980.0,
                               period_p99_us=1500.0, period_max_us=2000.0, late_periods=1,
                               late_steps=0),
        RunExperiment.Result(success=False, status="interrupted", reason="cancelled",
                             run_folder="/tmp/r", iterations_done=2,
                             errors=[errors(1), errors(2)], summary_json='{"a": 1}'),
    ]

    def plain(m):
        if hasattr(m, "get_fields_and_field_types"):
            return {f: plain(getattr(m, f)) for f in m.get_fields_and_field_types()}
        if isinstance(m, (list, tuple)) or hasattr(m, "tolist"):
            return [plain(v) for v in (m.tolist() if hasattr(m, "tolist") else m)]
        return "nan" if isinstance(m, float) and math.isnan(m) else m

    out = []
    for m in msgs:
        raw = serialize_message(m)
        back = deserialize_message(raw, type(m))
        out.append({"type": type(m).__name__, "sent": plain(m), "got": plain(back),
                    "hex": raw.hex()})
    print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def round_trip(env) -> dict[str, dict]:
    return {r["type"]: r for r in _run(ROUND_TRIP, env)}


def test_every_message_keeps_its_fields_through_cdr(round_trip):
    assert sorted(round_trip) == sorted([
        "TimeStats", "IterationErrors", "LearningEvent", "TimingReport", "RunStart",
        "RunReport", "RunExperiment_Goal", "RunExperiment_Feedback", "RunExperiment_Result"])
    for name, r in round_trip.items():
        assert r["got"] == r["sent"], name
    # the values the test set, read back (not only equal to what the child sent)
    fb = round_trip["RunExperiment_Feedback"]["got"]
    assert fb["errors"]["e_max_deg"] == [1.5, 2.5, -3.5, 4e-9]
    assert fb["errors"]["header"] == {"stamp": {"sec": 12, "nanosec": 345}, "frame_id": "s-2"}
    res = round_trip["RunExperiment_Result"]["got"]
    assert [e["iteration"] for e in res["errors"]] == [1, 2]
    assert round_trip["RunExperiment_Goal"]["got"]["overrides"] == [
        "plant.mode=realtime", "a.b=[1, 2]"]
    assert round_trip["LearningEvent"]["got"]["w_rel"] == "nan"
    assert round_trip["RunReport"]["got"]["x_dense"][-1] == 7.5


def test_cdr_layout_of_fixed_messages(round_trip):
    """Independent oracle: the little-endian CDR encoding written by hand (4-byte
    encapsulation header, then fields aligned to their size relative to the body)."""
    ts = struct.pack("<4s4d", b"\x00\x01\x00\x00", 1.25, 1.0, 7.5, 9.0)
    assert bytes.fromhex(round_trip["TimeStats"]["hex"]) == ts
    # int32 iteration; string (uint32 length incl. NUL, chars, NUL), pad to 8; int64 x2
    rs = struct.pack("<4siI4s4xqq", b"\x00\x01\x00\x00", 7, 4, b"s-7\x00", -(2 ** 62),
                     1_000_000)
    got = bytes.fromhex(round_trip["RunStart"]["hex"])
    assert len(got) == len(rs) == 36
    assert got[:16] + got[20:] == rs[:16] + rs[20:]  # Fast CDR leaves padding unwritten
