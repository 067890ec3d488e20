"""Issue 19, items 1-3 and 7, without starting a cell: every value a node or the batch
engine would refuse is refused by the launcher's up-front check (one line naming the
parameter, exit 2, no run folder); params files are read as rcl reads them; values the
launcher owns are refused in --set and files; the coordinator refuses a second path, a
live parameter changed from outside and a foreign message during its start wait, each with
one line and summary.json finalised."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from ros_helpers import PARAMS, new_domain

pytestmark = pytest.mark.timeout(240)


def _check(tmp_path: Path, sets: dict, iterations: int = 2, mode: str = "lockstep",
           source: Path = PARAMS):
    from scara_cell.run_folder import check_params, write_params

    return check_params(write_params(tmp_path / "check", source, sets), iterations, mode)


def _params_with(tmp_path: Path, name: str, text: str) -> Path:
    """A copy of params/ whose `name`.yaml is `text`."""
    import shutil

    src = tmp_path / "src"
    shutil.copytree(PARAMS, src)
    (src / f"{name}.yaml").write_bytes(text.encode() if isinstance(text, str) else text)
    return src


# -- params files read as rcl reads them ------------------------------------------------
SCALARS = ["5e-2", "8_388_608", "0x10", "010", "0b11", "1e400", "4.9e-324", "1_000.5",
           "inf", "nan", ".nan", "-.inf", "yes", "Off", "null", "~", "'5e-2'", '"12"', "+7",
           "0.", ".5", "1.0e-5", "9223372036854775808", "0x1p3", "12abc", "[1, 2]",
           "[1.0, 2.5]", "[a, b]", "[.nan, 1.0]", "[true, false]"]


def test_params_files_are_read_as_rcl_reads_them(tmp_path):
    """The oracle is rcl itself: a node created with the same --params-file."""
    import rclpy
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    from scara_common.config import load_ros_params

    text = "n:\n  ros__parameters:\n" + "".join(f"    p{i}: {v}\n"
                                                 for i, v in enumerate(SCALARS))
    f = tmp_path / "p.yaml"
    f.write_text(text)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=new_domain(), args=["--ros-args", "--params-file",
                                                          str(f)],
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = Node("n", context=ctx, automatically_declare_parameters_from_overrides=True)
        rcl = {f"p{i}": node.get_parameter(f"p{i}").value for i in range(len(SCALARS))}
        node.destroy_node()
    finally:
        ctx.try_shutdown()
    mine = load_ros_params(f, "n")
    for i, text in enumerate(SCALARS):
        a, b = rcl[f"p{i}"], mine[f"p{i}"]
        a = list(a) if not isinstance(a, (str, bool, int, float)) else a
        assert type(a) is type(b), (text, a, b)
        assert [type(x) for x in a] == [type(x) for x in b] if isinstance(a, list) else True
        assert str(a) == str(b) or (isinstance(a, float) and math.isnan(a) and math.isnan(b)
                                    ), (text, a, b)
    assert mine["p0"] == 0.05 and mine["p1"] == "8_388_608"  # the two cases


def test_a_written_override_reads_back_as_itself():
    from scara_common import ros_yaml

    doc = {"a": {"s": "5e-2", "t": "yes", "x": 1e-5, "n": 3, "l": [0.1, math.inf]}}
    assert ros_yaml.load(ros_yaml.dump(doc)) == doc


# -- the up-front check: what a node or the engine would refuse ---------------------------
@pytest.mark.parametrize("sets,message", [
    ({"path.travel": 0.7}, r"path nears a singularity .* exceeds path.max_cond = 10"),
    ({"path.dt": 1e-300}, r"parameter 'path.dt' = 1e-300 gives 2.5e\+299 samples"),
    ({"robot.a_x": 0}, r"the robot model \(or the path on it\) cannot be built \(Singular "
                       r"matrix\) \(this run's overrides: robot.a_x = 0\)"),
    ({"nominal.mismatch.a_x": 0}, r"parameter 'nominal.mismatch.a_x' = 0.0: a mismatch "
                                  r"factor must be above 0"),
    ({"nominal.a_x": 0.3}, r"parameter 'nominal.a_x' is no longer taken: the nominal model "
                           r"is robot.\* x nominal.mismatch.\*; set nominal.mismatch.a_x"),
    ({"friction.viscous": 1e308}, r"the plant's first step from the path's start failed "
                                  r".*friction.viscous = 1e\+308"),
    ({"idle_rate": 0}, r"parameter 'idle_rate' = 0.0 is below its minimum 0.1"),
    ({"idle_rate": "abc"}, r"parameter 'idle_rate' has the wrong type: 'abc' is a string, "
                           r"expected a double"),
    ({"reset_state": ["a"] * 8}, r"parameter 'reset_state' has the wrong type: .* a list of "
                                 r"strings, expected a list of doubles"),
    ({"reset_state": [0.1, 0.2]}, r"parameter 'reset_state' needs 8 entries"),
    ({"reset_state": [math.nan] * 4 + [0.05] + [math.nan] * 3},
     r"parameter 'reset_state' = .*an experiment starts every iteration at the path's start"),
    # the nominal model follows robot.l (factor 1): one --set changes plant and model
    ({"robot.l": 0.8}, r"discrete PD loop unstable: spectral radius 1.310 >= 1"),
    ({"seed": "8_388_608"}, r"parameter 'seed' has the wrong type: '8_388_608' is a string"),
    ({"fuzzy.kp_max": -600.0}, r"kp_min = -500.0 must be below kp_max = -600.0"),
    ({"markers.every": 0}, r"parameter 'markers.every'"),
    ({"plant.nothing": 1}, r"unknown parameter 'plant.nothing'"),
    ({"friction.viscos": 0.1}, r"unknown parameter 'friction.viscos'"),
])
def test_the_up_front_check_refuses_what_a_node_would(tmp_path, sets, message):
    with pytest.raises(ValueError, match=message):
        _check(tmp_path, sets)


def test_the_up_front_check_passes_the_defaults_and_gives_the_engines_report(tmp_path):
    from scara_control.config import load_experiment
    from scara_control.engine import build_setup, check_stability

    report, warning = _check(tmp_path, {"friction.viscous": 5e-2})
    engine = check_stability(build_setup(load_experiment(iterations=2)))
    assert report.as_dict() == engine.as_dict() and warning == ""


@pytest.mark.parametrize("item,message", [
    ("mode=realtime", r"parameter 'mode' is set by the launcher, not by --set: use "
                      r"--realtime"),
    ("mode=foo", r"parameter 'mode' is set by the launcher"),
    ("iterations=0", r"parameter 'iterations' is set by the launcher, not by --set: use "
                     r"--iterations N"),
    ("out_dir=/tmp/x", r"use --out DIR"),
    ("run_id=x", r"parameter 'run_id' is set by the coordinator before each run"),
    ("iteration=3", r"parameter 'iteration' is set by the coordinator"),
    ("reset_state=[a,1,1,1,1,1,1,1]", r"--set reset_state: .*sequence items of different "
                                      r"types"),
    ("path.travel=", r"--set path.travel: no value"),
])
def test_set_refuses_launcher_values_and_malformed_items(item, message):
    from scara_control.overrides import parse_sets

    with pytest.raises(ValueError, match=message):
        parse_sets([item])


@pytest.mark.parametrize("name,old,new,message", [
    ("scenario", "seed: 12345", "seed: 8_388_608",
     r"parameter 'seed' has the wrong type: '8_388_608' is a string"),
    ("viewer", "viewer:", "viewr:", r"section 'viewr' is no node of the cell"),
    ("plant", "    engine:", "    mode: realtime\n    engine:",
     r"parameter 'mode' is set by the launcher, not by a params file \(plant.yaml\)"),
    ("coordinator", "    record:", "    iterations: 3\n    record:",
     r"parameter 'iterations' is set by the launcher"),
    ("plant", "", "\x89PNG\r\n\x1a\n\x00\xff\xfe", r"parameter file .*plant.yaml is not "
                                                   r"UTF-8 text"),
])
def test_params_files_are_checked_as_the_nodes_read_them(tmp_path, name, old, new, message):
    text = (PARAMS / f"{name}.yaml").read_text()
    assert old in text
    text = text.replace(old, new, 1) if old else new
    src = _params_with(tmp_path, name, text.encode("latin-1") if not old else text)
    with pytest.raises(ValueError, match=message):
        _check(tmp_path, {}, source=src)


def test_a_params_file_double_in_exponent_form_is_a_double(tmp_path):
    text = (PARAMS / "plant.yaml").read_text().replace("viscous: 0.05", "viscous: 5e-2")
    assert "viscous: 5e-2" in text
    src = _params_with(tmp_path, "plant", text)
    _check(tmp_path, {}, source=src)
    from scara_control.config import load_experiment
    assert load_experiment(iterations=1, params_dir=src).plant.friction.viscous == 0.05


def test_the_batch_engine_refuses_what_it_cannot_reproduce(tmp_path, capsys):
    from scara_control import engine

    for item, message in (("reset_state=[.nan,.nan,.nan,.nan,0.05,.nan,.nan,.nan]",
                           "parameter 'reset_state' = "), ("mode=realtime",
                                                           "parameter 'mode' is set by")):
        assert engine.main(["--iterations", "1", "--out", str(tmp_path / "b"),
                            "--set", item]) == 2
        assert message in capsys.readouterr().err
    assert not (tmp_path / "b").exists()


# -- through the launcher's main: exit 2, one line, no run folder --------------------------
@pytest.mark.parametrize("argv,message", [
    (["--set", "path.travel=0.7"], "path nears a singularity"),
    (["--set", "robot.l=0.8"], "spectral radius 1.310"),
    (["--set", "mode=realtime"], "use --realtime"),
])
def test_the_launcher_refuses_before_start_with_one_line(tmp_path, capfd, monkeypatch,
                                                         argv, message):
    from scara_cell import cell

    monkeypatch.setenv("ROS_DOMAIN_ID", str(new_domain()))
    out = tmp_path / "run"
    assert cell.main(["run", "--iterations", "2", "--out", str(out), *argv]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("[run_experiment] error: ") and \
        message in err[0], err
    assert not out.exists()


# -- the coordinator: path, live parameters, foreign messages -----------------------------
@pytest.fixture
def coordinator(tmp_path):
    """A coordinator node (own context, no cell) whose service calls are `answers`."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from scara_cell.coordinator_node import Coordinator
    from scara_control.overrides import ros_args
    from scara_traj.path import make_reference
    from scara_sim.kinematics import Kinematics

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=new_domain(),
               signal_handler_options=SignalHandlerOptions.NO)
    c = Coordinator(ctx, [*ros_args(PARAMS, "coordinator"), "-p", "iterations:=2", "-p",
                          f"out_dir:={tmp_path / 'run'}", "-p", f"params_dir:={PARAMS}",
                          "-p", "session:=s"])
    exp = c.experiment
    c.reference = make_reference(exp.path, Kinematics(exp.robot))
    c.wait_for_cell = lambda: None
    c._set = lambda node, **v: None
    c.answers = {"ctrl_reset": "armed for 251 samples of run 's-{k}'", "traj_reset": "",
                 "plant_reset": '{{"iteration": {k}, "run_id": "s-{k}", "start_ns": 0, '
                                '"dt_ns": 1000000}}', "plant_start": ""}
    c.on_start = None

    def call(key):
        from scara_interfaces.msg import RunStart
        from scara_interfaces.srv import ResetRun
        from std_srvs.srv import Trigger

        if key == "plant_start" and c.on_start is not None:
            c.on_start()
        text = c.answers[key].format(k=c.k or 1)
        if key == "plant_reset":  # the plant's typed answer
            return ResetRun.Response(success=True, run=RunStart(**json.loads(text)))
        return Trigger.Response(success=True, message=text)

    c._call = call
    c._trigger = lambda key: call(key).message
    yield c
    c.node.destroy_node()
    ctx.try_shutdown()


def test_a_foreign_command_during_the_start_wait_ends_in_the_summary(coordinator, capsys):
    """A /joint_torque_cmd with the run id, taken while the coordinator waits on
    /plant/start: one line, exit 1, summary.json failed with the reason (was a traceback
    and a summary left 'running')."""
    from scara_common.cdr import joint_state_cdr
    from scara_cell.coordinator_node import spin

    c = coordinator
    c.on_start = lambda: c._on_stream("/joint_torque_cmd", joint_state_cdr(
        5_000_000, "s-1", [], [], [], [0.0] * 4))
    assert spin(c) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "[coordinator] error: iteration 1: refused /joint_torque_cmd: sample 0 stamped " \
           "5000000 ns, expected 0 ns" in err, err
    doc = json.loads((c.out / "summary.json").read_text())
    assert doc["status"] == "failed" and "refused /joint_torque_cmd" in doc["failed"]
    assert doc["stability"]["outcome"] == "stable"


def test_a_live_parameter_changed_from_outside_stops_the_run(coordinator, capsys):
    from scara_cell.coordinator_node import spin

    c = coordinator
    c.answers["plant_reset"] = ('{{"iteration": {k}, "run_id": "hand-1", "start_ns": 0, '
                                '"dt_ns": 1000000}}')
    assert spin(c) == 1
    err = capsys.readouterr().err
    assert "a live parameter was changed from outside" in err and "'hand-1'" in err, err
    assert json.loads((c.out / "summary.json").read_text())["status"] == "failed"


def test_a_second_planned_path_is_refused_copy_or_not(coordinator):
    from scara_cell.coordinator_node import CellError

    c = coordinator
    c._on_latched("/planned_path", b"first")
    c._check_path(1)
    c._on_latched("/planned_path", b"first")
    assert c.latched["/planned_path"] == b"first"
    with pytest.raises(CellError, match=r"iteration 2: refused a second /planned_path \(a "
                       r"copy of the path; publishers: none left\): the path is fixed"):
        c._check_path(2)
    c._on_latched("/planned_path", b"other")
    assert "a different path" in c.path_refused[1]
    assert c.latched["/planned_path"] == b"first"
