"""How long CI takes on this machine: clones the repository's HEAD into a temporary directory and
runs ``bash .ci/run`` there (a fresh venv, an empty compiled-solver cache), timing its phases from
the output; prints one JSON object.

wall_s: the whole run; install_s: until ruff reports (the venv and pip); checks_s: ruff and mypy;
pytest_s: pytest's own total; passed, failed, errors, skipped: pytest's summary; rc: the exit code.
``--repo PATH`` clones another checkout (default: this one); ``--log PATH`` keeps CI's output.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repo", default=str(Path(__file__).resolve().parent.parent))
    ap.add_argument("--log", default="")
    args = ap.parse_args()
    log = open(args.log, "w") if args.log else sys.stderr
    marks: dict[str, float] = {}
    tail: list[str] = []
    with tempfile.TemporaryDirectory(prefix="gaitplan-ci-") as d:
        clone = Path(d) / "ci"
        subprocess.run(["git", "clone", "-q", args.repo, str(clone)], check=True)
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=clone, capture_output=True,
                                text=True).stdout.strip()
        t0 = time.perf_counter()
        proc = subprocess.Popen(["bash", ".ci/run"], cwd=clone, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        assert proc.stdout is not None
        for line in proc.stdout:
            now = time.perf_counter() - t0
            if line.startswith("All checks passed!"):
                marks.setdefault("ruff", now)
            elif line.startswith("Success: no issues found"):
                marks.setdefault("mypy", now)
            elif "test session starts" in line:
                marks.setdefault("pytest", now)
            tail = (tail + [line.rstrip()])[-40:]
            print(line, end="", file=log, flush=True)
        rc = proc.wait()
        wall = time.perf_counter() - t0
    summary = next((ln for ln in reversed(tail) if re.search(r"\b(passed|failed)\b.* in [\d.]+s", ln)), "")
    counts = {k: int(m.group(1)) if (m := re.search(rf"(\d+) {k}", summary)) else 0
              for k in ("passed", "failed", "errors", "skipped")}
    took = re.search(r" in ([\d.]+)s", summary)
    out = {
        "commit_tested": commit, "cpu_count": os.cpu_count(), "rc": rc, "wall_s": round(wall, 1),
        "install_s": round(marks["ruff"], 1) if "ruff" in marks else None,
        "checks_s": round(marks["pytest"] - marks["ruff"], 1) if {"ruff", "pytest"} <= marks.keys() else None,
        "pytest_s": float(took.group(1)) if took else None, **counts, "summary": summary.strip("= "),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
