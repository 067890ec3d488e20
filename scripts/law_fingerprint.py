"""Per-law fingerprint of the batch engine: 3 iterations with the default params; prints
JSON {law: {...}} with sha256 of the errors, commands, true states and memory arrays, and
the per-iteration summary numbers as float hex. Run with PYTHONPATH at the tree to test:
    python scripts/law_fingerprint.py [law,law,...] > fp.json   (then diff two trees' files)
It uses only load_experiment/build_setup/run, so it runs on trees before and after the
law registry (issue 20) alike."""

import hashlib
import json
import sys

import numpy as np

BUILT_IN = ["feedforward_pd", "d_ilc", "pd_ilc", "ocl_pd_ilc", "noilc", "fuzzy_adaptive_ilc"]


def h(a):
    b = np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes()
    return hashlib.sha256(b).hexdigest()[:16]


def fingerprint(law: str) -> dict:
    from scara_control.config import load_experiment
    from scara_control.engine import build_setup, run

    setup = build_setup(load_experiment(iterations=3, overrides={"controller.name": law}))
    res = run(setup)
    mem = setup.controller.memory
    return {
        "iters": [{"e": h(r.e), "de": h(r.de), "tau": h(r.tau), "x": h(r.x),
                   "e_cont": h(r.e_cont) if r.e_cont is not None else None,
                   "e_max": [float(v).hex() for v in r.errors.e_max_deg],
                   "e_rms": [float(v).hex() for v in r.errors.e_rms_deg]}
                  for r in res.iterations],
        "memory": {n: h(mem.get(n)) for n in mem.names}, "mem_iters": mem.iterations,
        "radius": float(res.stability.radius_nominal).hex() if res.stability else None}


def main(argv: list[str]) -> int:
    laws = argv[0].split(",") if argv else BUILT_IN
    out = {}
    for law in laws:
        out[law] = fingerprint(law)
        print(law, "done", file=sys.stderr, flush=True)
    json.dump(out, sys.stdout, indent=1, sort_keys=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
