"""Reference gaits: g(p_pre) of a grid of children, shipped with gaitplan, so that a new patient's
first solve starts by homotopy in θ from the nearest one (``between_patients.py``) instead of
from the kinematic guess.

Cold starts from the kinematic guess have a long tail (a first attempt that wanders for
``max_iter`` iterations, then another); a homotopy over a few steps of θ does not. The grid runs
along the growth curve of ``benchmarks/population.py`` (15–60 kg, 1.0–1.8 m) with both knees at
15°; every patient of that range lies within ``RADIUS`` of one of them, the thesis's adult
beyond it (``solve_preop`` tries it from the nearest in one solve all the same). Each gait is
the reference patient's own solution of (7.32), checked physically when it was made; one whose
topology or transcription no longer matches is never used. Regenerate with
``python -m solver.homotopy.reference_gaits`` after a change of the NLP (``FORMAT_VERSION``);
``tests/test_reference_gaits.py`` fails until then. ``benchmarks/parametric_ocp.py`` measures a
new patient's first solve.
"""

from __future__ import annotations

import functools
import gzip
import json
import sys
from pathlib import Path

from ..model.anthropometry import exam_for, patient_from_exam
from ..model.exam import Exam
from ..ocp.gait_ocp import GaitOCP
from ..ocp.solution import GaitSolution, json_safe
from .between_patients import REFERENCE_START, acting, from_patient, nearest_patient, theta_distance

SIZES = ((15.0, 1.00), (19.0, 1.10), (24.0, 1.20), (30.0, 1.30), (36.0, 1.40), (43.0, 1.50), (50.0, 1.60),
         (56.0, 1.70), (60.0, 1.80))
"""(body mass kg, height m) of the reference children."""
KNEES_DEG = (15.0, 15.0)
"""Their knee flexion contractures (left, right): the middle of the 0–30° each side a clinic sees."""
RADIUS = 4.5
"""Largest θ distance (``theta_distance``, in homotopy steps) at which a reference is used. The
grid covers the population range within 3.75 (the knee bounds, 15° in 4° steps); the thesis's
adult is about 7 away. Beyond it a patient first gets one solve from the nearest (``solve_preop``)."""
STEPS_RADIUS = 7.0
"""Largest θ distance at which a patient beyond ``RADIUS`` still gets the homotopy's steps after
a failed one solve, before the kinematic guess: steps from 4.55 to 6.95 away reached a gait in
every case measured (2026-12-25, docs/patients.md) but one that no start reached."""
DATA = Path(__file__).parent / "data" / "reference_gaits.json.gz"


def age_for(height_m: float) -> float:
    """A child's age from height, about 6 cm a year from 0.75 m at 1 year: a rough stand-in that
    picks Jensen's mass fractions (anthropometry.py) where no age is known."""
    return min(18.0, max(2.0, 1.0 + (height_m - 0.75) / 0.06))


def reference_exams() -> list[Exam]:
    return [exam_for(m, h, KNEES_DEG, age_years=age_for(h),
                     name=f"{REFERENCE_START} ({m:g} kg, {h:.2f} m, knees {KNEES_DEG[0]:g}°/{KNEES_DEG[1]:g}°)")
            for m, h in SIZES]


@functools.cache
def _load(path: Path) -> tuple[GaitSolution, ...]:
    if not path.exists():
        return ()
    with gzip.open(path, "rt", encoding="utf-8") as f:
        return tuple(GaitSolution.from_dict(d) for d in json.load(f))


def load(path: Path = DATA) -> list[GaitSolution]:
    """Every reference gait on disk (none if the file is missing)."""
    return list(_load(path))


def near_references(ocp: GaitOCP, path: Path = DATA, radius: float = RADIUS) -> list[GaitSolution]:
    """The reference gaits within ``radius`` of ``ocp``'s patient; ``nearest_patient`` keeps
    those of its topology and transcription."""
    own, mask = ocp.model.theta(), acting(ocp.topology.passive)
    return [r for r in load(path) if theta_distance(r.theta, own, mask) <= radius]


def nearest_reference(ocp: GaitOCP, path: Path = DATA, radius: float = RADIUS) -> GaitSolution | None:
    return nearest_patient(ocp, near_references(ocp, path, radius))


def generate(path: Path = DATA) -> list[GaitSolution]:
    """Solve every reference child and write them to ``path``. Each gait is the lowest φ of the
    child's cold start from the kinematic guess and the homotopies in θ from its two neighbours
    on the grid (a pass up the grid, then one down): a cold start alone can land in a worse
    local minimum after a last-bit change of the NLP (56 kg once went from φ 0.4205 to 0.4552)."""
    exams = reference_exams()
    ocps = [GaitOCP(patient_from_exam(exam)) for exam in exams]
    out: list[GaitSolution] = []

    def keep(i: int, sol: GaitSolution, how: str) -> None:
        if sol.success and sol.checks.get("all_passed") and (i == len(out) or sol.objective < out[i].objective - 1e-9):
            sol.start = exams[i].name
            if i == len(out):
                out.append(sol)
            else:
                out[i] = sol
            print(f"{exams[i].name}: φ {sol.objective:.4f}, {sol.iterations} iterations ({how})", file=sys.stderr)

    for i, ocp in enumerate(ocps):
        keep(i, ocp.solve_from_guess(ocp.model.p()), "kinematic guess")
        if i > 0:
            keep(i, from_patient(ocp, out[i - 1]), "from the one below")
        if len(out) <= i:
            raise RuntimeError(f"{exams[i].name}: no start converged")
    for i in range(len(ocps) - 2, -1, -1):
        keep(i, from_patient(ocps[i], out[i + 1]), "from the one above")
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = json.dumps([json_safe(s.to_dict()) for s in out], allow_nan=False).encode()
    with gzip.GzipFile(path, "wb", mtime=0) as f:
        f.write(blob)
    _load.cache_clear()
    return out


if __name__ == "__main__":
    generate()
