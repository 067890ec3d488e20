"""Fuzzy gain scheduler of Section 3.2 (Eq. 8): the public API.

Rooms: `rules` (Tables 2 and 3, the sets, FuzzyConfig, domain maps), `inference` (exact
Mamdani inference and centroid), `surface` (the precomputed surface, the 1 kHz path),
`scheduler` (FuzzyScheduler: physical errors -> gain corrections). Readings of the paper:
src/scara_control/docs/fuzzy.md.
"""

from scara_control.fuzzy.inference import MamdaniInference
from scara_control.fuzzy.rules import (HALF_WIDTH, LABELS, N_JOINTS, N_SETS, TABLE_KD,
                                       TABLE_KD_PRINTED, TABLE_KP, DomainMapping, Evaluation,
                                       FuzzyConfig, FuzzyConfigError, FuzzyError,
                                       FuzzyInputError, FuzzySets, GainCorrection,
                                       OutsidePolicy, RuleBase, from_fuzzy, parse_table, smf,
                                       to_fuzzy, zmf)
from scara_control.fuzzy.scheduler import FuzzyScheduler
from scara_control.fuzzy.surface import SurfaceTable, build_surface_table, surface_table

__all__ = [
    "HALF_WIDTH", "LABELS", "N_JOINTS", "N_SETS", "TABLE_KD", "TABLE_KD_PRINTED", "TABLE_KP",
    "DomainMapping", "Evaluation", "FuzzyConfig", "FuzzyConfigError", "FuzzyError",
    "FuzzyInputError", "FuzzyScheduler", "FuzzySets", "GainCorrection", "MamdaniInference",
    "OutsidePolicy", "RuleBase", "SurfaceTable", "build_surface_table", "from_fuzzy", "parse_table", "smf",
    "surface_table", "to_fuzzy", "zmf"]
