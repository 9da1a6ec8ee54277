"""Section 7.1.6 as a benchmark: the switched walker's homotopy, its NLP sizes and wall time (goal
≤ 120 s); prints one JSON object. ``--steps K`` starts from a kinematic guess of K stance phases."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from solver.ocp.solution import json_safe  # noqa: E402
from solver.problems.switched_walker import switched_summary, switched_walker  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--indicators", default="omniscient", choices=("omniscient", "subsequent"))
    ap.add_argument("--steps", type=int, default=4)
    args = ap.parse_args()
    t0 = time.perf_counter()
    res = switched_walker(args.indicators, steps=args.steps)
    wall = time.perf_counter() - t0
    out = switched_summary(res)
    out["nlp_sizes"] = [{"gamma": i["gamma"], "intervals": i["intervals"], "variables": i["nlp_variables"],
                         "constraints": i["nlp_constraints"], "ipopt_iterations": i["iterations"],
                         "build_s": round(i["build_s"], 2), "solve_s": round(i["solve_s"], 2)}
                        for i in out.pop("iterations")]
    out.update({"benchmark": "switched_walker", "indicators": args.indicators, "guess_steps": args.steps,
                "wall_s": round(wall, 1), "goal_wall_s": 120, "goal_met": wall <= 120 and res.status == "success",
                "cpus": os.cpu_count()})
    print(json.dumps(json_safe(out), allow_nan=False))


if __name__ == "__main__":
    main()
