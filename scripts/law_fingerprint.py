"""Per-law fingerprint of the batch engine: 3 iterations with the default params; prints
JSON {law: {...}} with sha256 of the errors, commands, true states and memory arrays, and
the per-iteration summary numbers as float hex. Run with PYTHONPATH at the tree to test."""
import hashlib, json, sys
import numpy as np
from scara_control.config import load_experiment
from scara_control.engine import build_setup, run

LAWS = sys.argv[1].split(",") if len(sys.argv) > 1 else [
    "feedforward_pd", "d_ilc", "pd_ilc", "ocl_pd_ilc", "noilc", "fuzzy_adaptive_ilc"]
def h(a):
    return hashlib.sha256(np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes()).hexdigest()[:16]
out = {}
for law in LAWS:
    cfg = load_experiment(iterations=3, overrides={"controller.name": law})
    setup = build_setup(cfg)
    res = run(setup)
    mem = setup.controller.memory
    out[law] = {
        "iters": [{"e": h(r.e), "de": h(r.de), "tau": h(r.tau), "x": h(r.x),
                   "e_cont": h(r.e_cont) if r.e_cont is not None else None,
                   "e_max": [float(v).hex() for v in r.errors.e_max_deg],
                   "e_rms": [float(v).hex() for v in r.errors.e_rms_deg]}
                  for r in res.iterations],
        "memory": {n: h(mem.get(n)) for n in mem.names}, "mem_iters": mem.iterations,
        "radius": float(res.stability.radius_nominal).hex() if res.stability else None}
    print(law, "done", file=sys.stderr, flush=True)
json.dump(out, sys.stdout, indent=1, sort_keys=True)
