"""One C++17 translation unit against the headers and libraries of the installed `pin`
wheel (cmeel.prefix: Pinocchio, Boost) and `cmeel-eigen`; compile definitions as in the
wheel's lib/cmake/pinocchio/pinocchioTargets.cmake."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

from pybind11.setup_helpers import Pybind11Extension
from setuptools import setup


def cmeel_prefix() -> Path:
    """The cmeel.prefix holding the pinocchio that Python imports."""
    spec = importlib.util.find_spec("pinocchio")
    if spec is None or spec.origin is None:
        raise RuntimeError("scara_step needs the pin wheel installed (import pinocchio)")
    for parent in Path(spec.origin).resolve().parents:
        if parent.name == "cmeel.prefix":
            return parent
    raise RuntimeError(f"no cmeel.prefix above {spec.origin}")


prefix = cmeel_prefix()
lib = prefix / "lib"
ext = Pybind11Extension(
    "scara_step", ["scara_step.cpp"], cxx_std=17,
    include_dirs=[str(prefix / "include"), str(prefix / "include" / "eigen3")],
    define_macros=[("BOOST_MPL_LIMIT_LIST_SIZE", "30"), ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
                   ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
                   ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
                   ("PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", None), ("NDEBUG", None)],
    library_dirs=[str(lib)], libraries=["pinocchio_default",
                                         f"boost_python{sys.version_info[0]}{sys.version_info[1]}"],
    # the extension lands in site-packages beside cmeel.prefix
    runtime_library_dirs=["$ORIGIN/" + str(lib.relative_to(prefix.parent))],
    # no -march: the wheel's Eigen alignment (16 bytes, SSE2) must match
    extra_compile_args=["-O2", "-g0", "-Wno-deprecated-declarations"],
)
setup(ext_modules=[ext])
