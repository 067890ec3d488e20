"""One override path for the cell's parameters: the nodes, the batch engine and the scripts.

A run's parameters are ROS 2's own layering: each node gets its params files in the order of
`NODE_FILES` and then `overrides.yaml` (`--params-file` again: the later file wins), which
holds every `--set NAME=VALUE` routed to the node(s) that declare NAME. The batch engine
reads the same files in the same order with the same overrides (`node_params`), so a
`--set` means the same thing whichever way an experiment runs.
"""

from __future__ import annotations

import dataclasses
import re
import shutil
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml

from scara_common import ros_yaml
from scara_common.config import ParameterError, flatten, load_ros_params
from scara_common.paths import NODE_FILES  # each node's params files, in order

FILES = ("robot", "plant", "scenario", "trajectory", "controller", "coordinator", "viewer")
OVERRIDES_FILE = "overrides.yaml"


def _heads(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


# the controller node's own sections; + each installed law's (scara_control.laws)
CONTROLLER_HEADS = {"controller", "nominal", "memory", "robot"}


def node_heads() -> dict[str, set[str]]:
    """The first name segment of each node's parameters (from the config dataclasses the
    nodes declare; the nodes themselves refuse an unknown full name at start)."""
    from scara_control.laws import law_sections
    from scara_sim.disturbance import ScenarioConfig
    from scara_sim.plant import PlantConfig

    return {
        "plant": {"robot", "mode", "idle_rate", "reset_state"} | _heads(PlantConfig)
        | _heads(ScenarioConfig),
        "trajectory": {"robot", "path"},
        "controller": CONTROLLER_HEADS | {p.split(".")[0] for p in law_sections()},
        "coordinator": {"iterations", "startup_timeout", "service_timeout", "run_timeout",
                        "record", "session"},
        "viewer": {"robot", "markers"},
    }


# values the launcher (or the coordinator) owns: never in --set or a params file
LAUNCHER_OWNED = {
    "mode": "--realtime (lockstep without it)",
    "iterations": "--iterations N",
    "out_dir": "--out DIR",
    "params_dir": "--params DIR",
    "external_controller": "--controller external",
    "serve": "scripts/start_cell.sh (a cell that takes experiment goals)",
    "iteration": "none: the coordinator sets it before each run",
    "run_id": "none: the coordinator sets it before each run",
}


def check_owner(name: str, where: str) -> None:
    """ParameterError for a launcher-owned name given in `where` (--set, a file)."""
    how = LAUNCHER_OWNED.get(name)
    if how is None:
        return
    if how.startswith("none"):
        raise ParameterError(f"parameter '{name}' is set by the coordinator before each "
                             f"run, not by {where}")
    raise ParameterError(f"parameter '{name}' is set by the launcher, not by {where}: use "
                         f"{how}")


def parse_sets(items: Sequence[str]) -> dict[str, Any]:
    """{'NAME': value} of `NAME=YAML` items, each value read as rcl reads a params file
    (`5e-2` a double, `8_388_608` a string); ParameterError for a malformed item or a
    value the launcher owns."""
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ParameterError(f"--set expects NAME=VALUE, got {item!r}")
        check_owner(name, "--set")
        try:
            value = ros_yaml.load(text)
        except (yaml.YAMLError, ros_yaml.RosYamlError) as exc:
            first = str(exc).splitlines()[0] if str(exc) else "no value"
            raise ParameterError(f"--set {name}: {text!r} is not a YAML value ({first})"
                                 ) from None
        if value is None:
            raise ParameterError(f"--set {name}: no value")
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def check_files(src: Path) -> None:
    """The params files of `src` as the launcher copies them: each top-level section a
    node of the cell (its name, or '/**' for all), no value the launcher owns."""
    known = {*NODE_FILES, *(f"/{n}" for n in NODE_FILES), "/**"}
    for name in FILES:
        f = src / f"{name}.yaml"
        if not f.is_file():
            continue  # write_run_params names a missing file
        load_ros_params(f, "")  # ParameterError naming the file for bad text or YAML
        doc = ros_yaml.load(f.read_text()) or {}
        for section, body in doc.items():
            if section not in known:
                raise ParameterError(f"parameter file {f}: section '{section}' is no node "
                                     "of the cell (plant, trajectory, controller, "
                                     "coordinator, viewer; /** for all)")
            params = body.get("ros__parameters") if isinstance(body, dict) else None
            for key in flatten(params) if isinstance(params, dict) else ():
                check_owner(key, f"a params file ({f.name})")


def route(overrides: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Split flat overrides by node; ParameterError for a name no node declares."""
    heads = node_heads()
    out: dict[str, dict[str, Any]] = {n: {} for n in NODE_FILES}
    for name, value in overrides.items():
        check_owner(name, "--set")
        head = name.split(".")[0]
        nodes = [n for n, h in heads.items() if head in h]
        if not nodes:
            raise ParameterError(f"unknown parameter '{name}' (no node of the cell has "
                                 f"'{head}' parameters)")
        for n in nodes:
            out[n][name] = value
    return out


def _nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    tree: dict[str, Any] = {}
    for name, value in flat.items():
        node = tree
        parts = name.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ParameterError(f"parameter '{name}' conflicts with another override")
        node[parts[-1]] = value
    return tree


def write_run_params(src: Path, dst: Path, overrides: Mapping[str, Any]) -> Path:
    """Copy the params files of `src` unchanged into `dst` and write `dst/overrides.yaml`:
    the overrides `src` already has (a run's params/ given as --params) with `overrides`
    over them, so a run reproduced from another run's params is that run."""
    check_files(src)
    routed = route({**read_overrides(src), **overrides})
    dst.mkdir(parents=True, exist_ok=True)
    for name in FILES:
        f = src / f"{name}.yaml"
        if not f.is_file():
            raise ParameterError(f"parameter file not found: {f}")
        shutil.copyfile(f, dst / f.name)
    doc = {node: {"ros__parameters": _nest(values)} for node, values in routed.items()
           if values}
    text = "# --set overrides of this run (the last --params-file of each node)\n"
    text += ros_yaml.dump(doc) if doc else "{}\n"
    (dst / OVERRIDES_FILE).write_text(text)
    return dst / OVERRIDES_FILE


def read_overrides(params_dir: Path) -> dict[str, Any]:
    """The flat `--set` values recorded in `params_dir/overrides.yaml` ({} without one)."""
    f = params_dir / OVERRIDES_FILE
    if not f.is_file() or not ros_yaml.load(f.read_text()):
        return {}
    flat: dict[str, Any] = {}
    for node in NODE_FILES:
        flat.update(load_ros_params(f, node))
    return flat


def param_files(params_dir: Path, node: str) -> list[Path]:
    """The files node `node` reads, in order, overrides.yaml last when present."""
    files = [params_dir / f"{f}.yaml" for f in NODE_FILES[node]]
    if (params_dir / OVERRIDES_FILE).is_file():
        files.append(params_dir / OVERRIDES_FILE)
    return files


def ros_args(params_dir: Path, node: str, namespace: str = "",
             folder: Path | None = None) -> list[str]:
    """The --ros-args of one node of the cell; in `namespace` (check_namespace's form),
    its files' copies in `folder` (namespaced_file) and `-r __ns:=NAMESPACE`."""
    out = ["--ros-args"]
    for f in param_files(params_dir, node):
        if namespace:
            if folder is None:
                raise ValueError("a namespaced node needs a folder for its params files")
            f = namespaced_file(f, namespace, folder)
        out += ["--params-file", str(f)]
    return out + (["-r", f"__ns:={namespace}"] if namespace else [])


_NAMESPACE = re.compile(r"(/[A-Za-z_][A-Za-z0-9_]*)+")
_SECTION = re.compile(r"^/?([A-Za-z_][A-Za-z0-9_]*):", re.M)  # 'plant:' or '/plant:'


class NamespaceError(ValueError):
    """Not a ROS namespace the cell can run in."""


def check_namespace(text: str) -> str:
    """'' (no namespace), or the namespace as '/a' or '/a/b' ('a', 'a/b/' accepted)."""
    if text in ("", "/"):
        return ""
    ns = "/" + text.strip("/")
    if not _NAMESPACE.fullmatch(ns):
        raise NamespaceError(f"--namespace {text!r} is not a ROS namespace (names of "
                             "letters, digits and _, not starting with a digit, joined by /)")
    return ns


def namespaced_file(path: Path, namespace: str, folder: Path) -> Path:
    """A copy of params file `path` in `folder` for nodes in `namespace`: rcl matches a
    section 'plant' only to the node /plant, so each node section names /NS/plant; '/**'
    sections apply anywhere and stay."""
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / path.name
    out.write_text(_SECTION.sub(lambda m: f"{namespace}/{m.group(1)}:", path.read_text()))
    return out


def node_params(params_dir: Path, node: str, overrides: Mapping[str, Any] | None = None
                ) -> dict[str, Any]:
    """The flat parameters node `node` starts with: its files in order, then `overrides`
    routed to it (what rclpy makes of the same --params-file arguments)."""
    flat: dict[str, Any] = {}
    for f in param_files(params_dir, node):
        if f.name == OVERRIDES_FILE and not ros_yaml.load(f.read_text()):
            continue
        flat.update(load_ros_params(f, node))
    flat.update(route(overrides or {})[node])
    return flat
