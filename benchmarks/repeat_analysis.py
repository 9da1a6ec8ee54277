"""A worst-case analysis run twice through the worker's job runner; prints one JSON object.

The second run of the same patient and box finds every lower-level solution in the solution
cache (SQLite in a temporary directory). The compiled solver is loaded before timing.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
import uuid
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from service import lifecycle  # noqa: E402
from service.models import Job  # noqa: E402
from service.settings import Settings  # noqa: E402
from service.storage import create_key, migrate, request_hash, session_scope  # noqa: E402
from solver.problems.gait7 import OMEGA_DEG, P_NOM_DEG, thesis_patient  # noqa: E402
from worker.context import ocp_for  # noqa: E402
from worker.runner import run_job  # noqa: E402


def main() -> None:
    model = thesis_patient()
    ocp_for(model)
    with tempfile.TemporaryDirectory() as d:
        url = f"sqlite:///{d}/bench.db"
        migrate(url)
        create_key(url, "bench")
        settings = Settings(DATABASE_URL=url)
        request = {"model": model.to_dict(), "options": {"starts": 1},
                   "intervention": {"parameters": list(model.parameters), "p_nominal_deg": list(P_NOM_DEG),
                                    "box_deg": [list(b) for b in OMEGA_DEG], "assessment": "objective"}}
        walls, results = [], []
        for _ in range(2):
            jid = str(uuid.uuid4())
            with session_scope(url) as s:
                s.add(lifecycle.submit(Job(id=jid, tenant_id="bench", type="worst_case", patient_id="p",
                                           request=request, request_hash=request_hash(request))))
            t = time.perf_counter()
            run_job(jid, settings)
            walls.append(time.perf_counter() - t)
            with session_scope(url) as s:
                j = s.get(Job, jid)
                results.append((j.state, j.result or {}))
    (s1, r1), (s2, r2) = results
    print(json.dumps({
        "cpu_count": os.cpu_count(), "states": [s1, s2],
        "first_wall_s": round(walls[0], 2), "second_wall_s": round(walls[1], 3),
        "speedup": round(walls[0] / walls[1], 1),
        "first_lower_level_solves": r1.get("lower_level_solves"),
        "second_lower_level_solves": r2.get("lower_level_solves"),
        "second_cache_hits": r2.get("cache_hits"), "phi_worst": [r1.get("phi_worst"), r2.get("phi_worst")],
    }))


if __name__ == "__main__":
    main()
