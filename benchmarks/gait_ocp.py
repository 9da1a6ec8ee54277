"""Speed of the gait OCP (7.32) on this machine; prints one JSON object.

build_s: building the NLP and compiling its four solvers from an empty cache (once per topology
and machine); build_cached_s: the same with the compiled solvers on disk.
cold_solve_s: p_pre from the kinematic guess. warm_solve_*: solves 1° away from a neighbour.
homotopy_s: 20° → 5° in 4 steps from g(p_pre).
"""

from __future__ import annotations

import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from solver.homotopy.continuation import homotopy  # noqa: E402
from solver.ocp import compiled_cache  # noqa: E402
from solver.ocp.gait_ocp import GaitOCP  # noqa: E402
from solver.problems.gait7 import thesis_patient  # noqa: E402


def _hess_share(ocp: GaitOCP) -> float:
    st = ocp.nlp_solver("warm_near").stats()
    total = sum(v for k, v in st.items() if k.startswith("t_wall_nlp"))
    return st.get("t_wall_nlp_hess_l", 0.0) / total if total else 0.0


def main() -> None:
    model = thesis_patient()
    with tempfile.TemporaryDirectory() as d:
        os.environ["GAITPLAN_CACHE_DIR"] = d
        t = time.perf_counter()
        GaitOCP(model).load_solvers()
        build_s = time.perf_counter() - t
        compiled_cache._LOADED.clear()  # as a fresh process would: read the compiled solvers from disk
        t = time.perf_counter()
        ocp = GaitOCP(model)
        ocp.load_solvers()
        build_cached_s = time.perf_counter() - t
        p_pre = model.p()
        t = time.perf_counter()
        preop = ocp.solve_from_guess(p_pre)
        cold_s = time.perf_counter() - t
        t = time.perf_counter()
        h = homotopy(ocp, preop, tuple(math.radians(5.0) for _ in p_pre), 4)
        homotopy_s = time.perf_counter() - t
        warm, iters, ipopt = [], [], []
        current = preop
        for deg in (19, 18, 17, 16, 15, 14, 13):
            t = time.perf_counter()
            s = ocp.solve((math.radians(deg), math.radians(deg)), current)
            warm.append(time.perf_counter() - t)
            iters.append(s.iterations)
            ipopt.append(s.wall_s)
            current = s
    print(json.dumps({
        "cpu_count": os.cpu_count(),
        "threads": ocp.options.threads,
        "build_s": round(build_s, 2),
        "build_cached_s": round(build_cached_s, 2),
        "cold_solve_s": round(cold_s, 3),
        "cold_iterations": preop.iterations,
        "cold_status": preop.status,
        "homotopy_s": round(homotopy_s, 3),
        "homotopy_status": h.status,
        "homotopy_iterations": [st["iterations"] for st in h.steps],
        "warm_solve_median_s": round(statistics.median(warm), 3),
        "warm_solve_s": [round(w, 3) for w in warm],
        "iterations_warm_median": statistics.median(iters),
        "s_per_iteration_warm": round(sum(ipopt) / sum(iters), 4),
        "warm_ipopt_median_s": round(statistics.median(ipopt), 3),
        "hessian_share_of_ipopt": round(_hess_share(ocp), 2),
        "nlp_variables": ocp.layout.size,
        "nlp_constraints": len(ocp.lbg),
    }))


if __name__ == "__main__":
    main()
