"""The whole worst-case analysis of the thesis patient (Section 7.2.5) by each upper level in one
run — the gradient method (exact sensitivities, bilevel/gradient.py) and BOBYQA — and the same
on a box the thesis never prints (asymmetric); prints one JSON object.

Per method and box: wall_s, the whole analysis from nothing (pre-op solve from the kinematic
guess, homotopy p_pre → p_nom, the upper level; a fresh OCP object, the compiled solvers on disk);
after_preop_s, from g(p_pre) on (homotopy and upper level); upper_level_s, the upper level alone
(from its first evaluation); lower_level_solves; p and φ of
the worst case. ``speedup`` is BOBYQA's time over the gradient's, whole and upper level alone;
``whole_bound`` is BOBYQA's whole time over the gradient run's time without its upper level (the
pre-op solve and the homotopy to p_nom, which both methods do, and the first evaluation at p_nom,
whose objective gradient costs milliseconds): the whole speedup an upper level that cost nothing
would give in this run.
``speedup_iterations``: the same ratios in IPOPT iterations (``*_iterations`` of each run), which
do not move with the host's speed as seconds do; ``whole_bound_free_homotopy`` is the whole ratio
if, besides the upper level, the homotopy p_pre → p_nom cost neither method anything.
build_cold_s (with --cold-build): compiling the solvers, once per model structure and machine.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from solver.bilevel.box import Box  # noqa: E402
from solver.bilevel.worst_case import analyse  # noqa: E402
from solver.homotopy.patient_gait import solve_preop  # noqa: E402
from solver.model.patient import PatientModel  # noqa: E402
from solver.ocp.gait_ocp import GaitOCP  # noqa: E402
from solver.problems.gait7 import OMEGA_DEG, P_NOM_DEG, TABLE_7_6, thesis_patient  # noqa: E402

CASES = {"7.2.5": (OMEGA_DEG, P_NOM_DEG), "asymmetric": (((2.0, 12.0), (0.0, 6.0)), (7.0, 3.0))}
METHODS = ("gradient", "bobyqa")


@dataclass
class Run:
    wall_s: float
    after_preop_s: float
    """From g(p_pre) on: the homotopy p_pre → p_nom and the upper level."""
    upper_level_s: float
    preop_s: float
    """The pre-operative solve from the kinematic guess, every attempt."""
    status: str
    method: str
    p_worst_deg: list[float]
    phi_worst: float
    phi_preop: float
    verdict: str
    lower_level_solves: int
    upper_level_evaluations: int
    homotopy_solves: int
    preop_iterations: int
    """IPOPT iterations (GaitOCP.ipopt_iterations) of the pre-operative solve, every attempt."""
    homotopy_iterations: int
    """Of the homotopy p_pre → p_nom."""
    upper_level_iterations: int
    """Of the upper level's lower-level solves."""
    runs_wall_s: list[float] | None = None

    @property
    def iterations(self) -> int:
        return self.preop_iterations + self.homotopy_iterations + self.upper_level_iterations


def run(model: PatientModel, box_deg: tuple, nominal_deg: tuple, method: str) -> Run:
    ocp = GaitOCP(model)
    ocp.load_solvers()
    box = Box(tuple(math.radians(lo) for lo, _ in box_deg), tuple(math.radians(hi) for _, hi in box_deg))
    stages: dict[str, tuple[float, int]] = {}
    t = time.perf_counter()
    preop = solve_preop(ocp)
    t_pre = time.perf_counter()
    it_pre = ocp.ipopt_iterations

    def progress(ev: dict) -> None:
        stages.setdefault(ev["stage"], (time.perf_counter() - t, ocp.ipopt_iterations))

    r = analyse(ocp, box, "worst_case", tuple(math.radians(v) for v in nominal_deg), preop=preop, progress=progress,
                method=method)
    end = time.perf_counter()
    wall = end - t
    s = r.summary()
    upper, it_upper = stages.get("gradient", stages.get("bobyqa", (wall, ocp.ipopt_iterations)))
    return Run(round(wall, 2), round(end - t_pre, 2), round(wall - upper, 2), round(t_pre - t, 2), s["status"],
               s["method"], s["p_worst_deg"], s["phi_worst"], s["phi_preop"], s["verdict"], s["lower_level_solves"],
               s["upper_level_evaluations"], s["homotopy_solves"], it_pre, it_upper - it_pre,
               ocp.ipopt_iterations - it_upper)


def fastest(model: PatientModel, box_deg: tuple, nominal_deg: tuple, repeat: int) -> tuple[Run, Run]:
    """Each method ``repeat`` times, alternating; the fastest run of each, with every run's time."""
    runs: dict[str, list[Run]] = {m: [] for m in METHODS}
    for _ in range(repeat):
        for m in METHODS:
            runs[m].append(run(model, box_deg, nominal_deg, m))
    best = []
    for m in METHODS:
        r = min(runs[m], key=lambda x: x.wall_s)
        r.runs_wall_s = [x.wall_s for x in runs[m]]
        best.append(r)
    return best[0], best[1]


def main() -> None:
    repeat = int(sys.argv[sys.argv.index("--repeat") + 1]) if "--repeat" in sys.argv else 2
    model = thesis_patient()
    out: dict[str, object] = {"cpu_count": os.cpu_count()}
    cases: dict[str, dict[str, object]] = {}
    with tempfile.TemporaryDirectory() as d:
        if "--cold-build" in sys.argv:
            os.environ["GAITPLAN_CACHE_DIR"] = d
            t = time.perf_counter()
            GaitOCP(model).load_solvers()
            out["build_cold_s"] = round(time.perf_counter() - t, 2)
        for name, (box_deg, nominal_deg) in CASES.items():
            g, b = fastest(model, box_deg, nominal_deg, repeat)
            cases[name] = {
                "gradient": asdict(g), "bobyqa": asdict(b),
                "agreement": {"p_deg": max(abs(x - y) for x, y in zip(g.p_worst_deg, b.p_worst_deg, strict=True)),
                              "phi_relative": abs(g.phi_worst - b.phi_worst) / abs(b.phi_worst)},
                "speedup": {"whole": round(b.wall_s / g.wall_s, 2),
                            "upper_level": round(b.upper_level_s / max(g.upper_level_s, 1e-3), 2),
                            "whole_bound": round(b.wall_s / max(g.wall_s - g.upper_level_s, 1e-3), 2)},
                "speedup_iterations": {
                    "whole": round(b.iterations / g.iterations, 2),
                    "upper_level": round(b.upper_level_iterations / max(g.upper_level_iterations, 1), 2),
                    "whole_bound": round(b.iterations / (g.iterations - g.upper_level_iterations), 2),
                    "whole_bound_free_homotopy": round((b.preop_iterations + b.upper_level_iterations)
                                                       / g.preop_iterations, 2)},
            }
            if name == "7.2.5":
                out |= {"wall_s": g.wall_s, "after_preop_s": g.after_preop_s, "upper_level_s": g.upper_level_s,
                        "preop_s": g.preop_s, "bobyqa_after_preop_s": b.after_preop_s,
                        "p_worst_deg": g.p_worst_deg, "phi_worst": g.phi_worst,
                        "lower_level_solves": g.lower_level_solves, "bobyqa_wall_s": b.wall_s,
                        "bobyqa_upper_level_s": b.upper_level_s, "bobyqa_lower_level_solves": b.lower_level_solves,
                        "speedup_whole": cases[name]["speedup"]["whole"],
                        "speedup_whole_bound": cases[name]["speedup"]["whole_bound"],
                        "speedup_whole_iterations": cases[name]["speedup_iterations"]["whole"],
                        "speedup_whole_bound_iterations": cases[name]["speedup_iterations"]["whole_bound"]}
    out["cases"] = cases
    out["phi_worst_thesis"] = TABLE_7_6[10.0][2]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
