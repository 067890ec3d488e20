"""The law registry: every law is found through the Python entry points of group
`scara.laws` (scara_control.law_api), the built-in ones as any other (setup.py).

The same distribution can be visible twice (the venv's editable install and colcon's
egg-info under ros_ws/): entry points with the same name and target are one law; the same
name with two targets is an error naming both.
"""

from __future__ import annotations

import functools
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from scara_control.law_api import (ENTRY_POINT_GROUP, LawPluginError, LawSpec,
                                   UnknownLawError)


NONE = ("none (no entry point of group 'scara.laws': scripts/setup.sh registers "
        "scara_control's, docs/laws.md)")


def _dist(ep: EntryPoint) -> str:
    d = getattr(ep, "dist", None)
    return d.metadata["Name"] if d is not None else "?"


@functools.lru_cache(maxsize=1)
def _entry_points() -> dict[str, EntryPoint]:
    found: dict[str, EntryPoint] = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        old = found.get(ep.name)
        if old is not None and old.value != ep.value:
            raise LawPluginError(
                f"law '{ep.name}' is registered twice with different targets: "
                f"'{old.value}' (distribution '{_dist(old)}') and '{ep.value}' "
                f"(distribution '{_dist(ep)}')")
        found.setdefault(ep.name, ep)
    return found


def law_names() -> tuple[str, ...]:
    """The names of the installed laws (sorted; nothing is imported)."""
    return tuple(sorted(_entry_points()))


@functools.lru_cache(maxsize=None)
def get_law(name: str) -> LawSpec:
    """The LawSpec registered as `name`; UnknownLawError lists the installed names,
    LawPluginError names a plug-in that fails to load."""
    eps = _entry_points()
    ep = eps.get(name)
    if ep is None:
        raise UnknownLawError(f"unknown controller '{name}'; installed laws: "
                              f"{', '.join(sorted(eps)) or NONE}")
    try:
        spec: Any = ep.load()
    except Exception as exc:  # a plug-in's own failure, reported with where it came from
        raise LawPluginError(f"law '{name}' (entry point '{ep.value}' of distribution "
                             f"'{_dist(ep)}') failed to load: {type(exc).__name__}: "
                             f"{exc}") from exc
    if not isinstance(spec, LawSpec):
        raise LawPluginError(f"law '{name}' (entry point '{ep.value}' of distribution "
                             f"'{_dist(ep)}') is a {type(spec).__name__}, not a LawSpec")
    if spec.name != name:
        raise LawPluginError(f"law '{name}' (entry point '{ep.value}' of distribution "
                             f"'{_dist(ep)}') is registered under another name: "
                             f"its LawSpec says '{spec.name}'")
    return spec


def check_law_name(name: str) -> str:
    """`name` if a law of that name is installed (UnknownLawError otherwise)."""
    if name not in _entry_points():
        get_law(name)
    return name


def loadable_laws() -> list[LawSpec]:
    """Every installed law that loads (broken plug-ins are skipped here; they fail with
    LawPluginError when chosen)."""
    out = []
    for name in law_names():
        try:
            out.append(get_law(name))
        except LawPluginError:
            continue
    return out


def law_sections() -> dict[str, type]:
    """{namespace or section prefix: dataclass} of every loadable law (for validation and
    the controller node's declarations); a section two laws share must be the same type."""
    out: dict[str, type] = {}
    for spec in loadable_laws():
        for prefix, cls in ((spec.namespace, spec.config), *spec.sections.items()):
            if out.setdefault(prefix, cls) is not cls:
                raise LawPluginError(f"law '{spec.name}': parameter section '{prefix}' is "
                                     f"already another law's ({out[prefix].__name__})")
    return out


def refresh() -> None:
    """Forget what was found (tests that install a law at run time)."""
    _entry_points.cache_clear()
    get_law.cache_clear()
