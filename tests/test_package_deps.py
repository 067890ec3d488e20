"""Package conventions: every import is a declared dependency (package.xml for the ament
packages, pyproject.toml for the plain-Python scara_study), and the packages have layers
(scara_common at the bottom, no import upwards; test_import_graph checks modules); the
interface package (ament_cmake, no Python of its own) is a rosidl package, and
scripts/build_ws.sh builds every package under src/."""

from __future__ import annotations

import ast
import re
import sys
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
LAYERS = ["scara_common", "scara_sim", "scara_traj", "scara_control", "scara_cell",
          "scara_study"]  # bottom first
PLAIN = {"scara_study"}  # plain Python: dependencies in pyproject.toml, outside colcon
# pyproject.toml's distribution names -> the rosdep keys used below
PIP_KEYS = {"numpy": "python3-numpy", "scipy": "python3-scipy", "pyyaml": "python3-yaml",
            "matplotlib": "python3-matplotlib", "dask": "python3-dask-pip",
            "distributed": "python3-distributed-pip", "pyarrow": "python3-pyarrow-pip",
            "tqdm": "python3-tqdm"}
# import name -> the rosdep key package.xml declares for it
KEYS = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
        "matplotlib": "python3-matplotlib", "pinocchio": "pinocchio",
        "skfuzzy": "python3-scikit-fuzzy-pip", "rosbags": "python3-rosbags-pip",
        "mcap": "python3-mcap", "dask": "python3-dask-pip",
        "distributed": "python3-distributed-pip", "pyarrow": "python3-pyarrow-pip",
        "tqdm": "python3-tqdm", "mujoco": "python3-mujoco-pip"}
ROS = {"rclpy", "rcl_interfaces", "builtin_interfaces", "sensor_msgs", "std_msgs", "std_srvs",
       "geometry_msgs", "visualization_msgs",
       "nav_msgs", "trajectory_msgs", "rosgraph_msgs", "ament_index_python", "lifecycle_msgs",
       "action_msgs", "scara_interfaces", "diagnostic_msgs"}
# this repository's optional compiled extensions, no ROS packages (src/scara_step, built by
# scripts/setup.sh where a compiler is): every import of one must handle ImportError
OPTIONAL = {"scara_step"}
# this repository's rosidl interface packages (ament_cmake): imported by name, declared by name
INTERFACES = {"scara_interfaces"}


def _imports(pkg: str) -> dict[str, set[str]]:
    """{top-level module imported: {files importing it}} over the package's modules (lazy
    imports inside functions included)."""
    out: dict[str, set[str]] = {}
    for f in sorted((SRC / pkg / pkg).rglob("*.py")):
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            for n in names:
                out.setdefault(n.split(".")[0], set()).add(f.name)
    return out


def _declared(pkg: str) -> set[str]:
    if pkg in PLAIN:  # the project's own packages come from src/ (scripts/setup.sh)
        deps = tomllib.loads((SRC / pkg / "pyproject.toml").read_text())["project"]
        return {PIP_KEYS[d] for d in deps["dependencies"]} | set(LAYERS[:LAYERS.index(pkg)])
    root = ET.parse(SRC / pkg / "package.xml").getroot()
    return {e.text.strip() for tag in ("exec_depend", "depend") for e in root.iter(tag)
            if e.text}


@pytest.mark.parametrize("pkg", LAYERS)
def test_every_import_is_a_declared_dependency(pkg):
    declared = _declared(pkg)
    missing = []
    for mod, files in sorted(_imports(pkg).items()):
        if mod in sys.stdlib_module_names or mod in (pkg, "__future__") or mod in OPTIONAL:
            continue
        key = KEYS.get(mod, mod if (mod in ROS or mod in LAYERS or mod in INTERFACES) else None)
        if key is None:
            missing.append(f"{mod} (no rosdep key known; used in {sorted(files)})")
        elif key not in declared:
            missing.append(f"{key} (for 'import {mod}' in {sorted(files)})")
    assert missing == [], f"{pkg}/package.xml lacks: {missing}"


def _guarded_imports(tree: ast.AST) -> set[int]:
    """ids of the import nodes inside a try body with an ImportError (or broader) handler."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Try) and any(
                h.type is None or any(isinstance(n, ast.Name) and n.id in (
                    "ImportError", "ModuleNotFoundError", "Exception") for n in ast.walk(h.type))
                for h in node.handlers):
            out |= {id(n) for stmt in node.body for n in ast.walk(stmt)
                    if isinstance(n, (ast.Import, ast.ImportFrom))}
    return out


@pytest.mark.parametrize("pkg", LAYERS)
def test_optional_extensions_are_imported_under_try(pkg):
    bare = []
    for f in sorted((SRC / pkg / pkg).rglob("*.py")):
        tree = ast.parse(f.read_text(), str(f))
        guarded = _guarded_imports(tree)
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
            if any(n.split(".")[0] in OPTIONAL for n in names) and id(node) not in guarded:
                bare.append(f"{f.name}:{node.lineno}")
    assert bare == [], f"unguarded imports of optional extensions: {bare}"


@pytest.mark.parametrize("pkg", LAYERS)
def test_no_import_upwards(pkg):
    below = LAYERS[:LAYERS.index(pkg)]
    above = set(LAYERS) - set(below) - {pkg}
    used = set(_imports(pkg)) & above
    assert used == set(), f"{pkg} imports the higher layer(s) {sorted(used)}"


def test_declared_scara_dependencies_follow_the_layers():
    for pkg in LAYERS:
        deps = _declared(pkg) & set(LAYERS)
        assert deps <= set(LAYERS[:LAYERS.index(pkg)]), (pkg, deps)


@pytest.mark.parametrize("pkg", LAYERS)
def test_no_stale_python_dependency(pkg):
    used = {KEYS[m] for m in _imports(pkg) if m in KEYS}
    stale = {d for d in _declared(pkg) if d.startswith("python3-") and d != "python3-pytest"
             } - used
    assert stale == set(), f"{pkg} declares unused {sorted(stale)}"


@pytest.mark.parametrize("pkg", sorted(INTERFACES))
def test_interface_package_is_a_rosidl_package(pkg):
    root = ET.parse(SRC / pkg / "package.xml").getroot()
    tags = {(e.tag, (e.text or "").strip()) for e in root.iter()}
    assert {("build_type", "ament_cmake"), ("buildtool_depend", "ament_cmake"),
            ("buildtool_depend", "rosidl_default_generators"),
            ("exec_depend", "rosidl_default_runtime"),
            ("member_of_group", "rosidl_interface_packages")} <= tags
    assert not (SRC / pkg / "setup.py").exists()
    # every interface file is generated (named in rosidl_generate_interfaces)
    cmake = (SRC / pkg / "CMakeLists.txt").read_text()
    files = sorted(str(f.relative_to(SRC / pkg)) for d in ("msg", "srv", "action")
                   for f in (SRC / pkg).glob(f"{d}/*.{d}"))
    assert files and all(f'"{f}"' in cmake for f in files), files


def test_build_ws_builds_every_package():
    """scripts/build_ws.sh names each package under src/ with a package.xml in one group:
    the ament_python packages (plus the example under examples/) or the interface
    packages."""
    text = (SRC.parent / "scripts" / "build_ws.sh").read_text()
    groups = {m[0]: m[1].split() for m in re.findall(r"^(\w+_pkgs)=\(([^)]*)\)", text, re.M)}
    assert set(groups) == {"py_pkgs", "if_pkgs"}
    assert sorted(groups["if_pkgs"]) == sorted(INTERFACES)
    assert sorted(groups["py_pkgs"] + groups["if_pkgs"]) == sorted(
        [p.parent.name for p in SRC.glob("*/package.xml")] + ["scara_external_example"])
