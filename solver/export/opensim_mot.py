"""OpenSim motion files (``.mot``, Storage format version 1) of a gait solution.

Columns are the sagittal coordinates of OpenSim's gait2392/gait2354 models with their sign
conventions (docs/exports.md):

- the model's trunk and pelvis are one body; its anatomical pelvis sits δ forward of the trunk axis
  (``PELVIS_FORWARD_OF_TRUNK_DEG``, measured/gait.py): pelvis_tilt = φ_p − δ, lumbar_extension = δ
  (so the torso leans φ_p), hip_flexion = φ_h + δ (flexion positive, from the pelvis, as a lab
  measures it; the thigh's orientation is the model's), knee_angle = −φ_k (flexion negative);
- pelvis_tx/ty: gait2392's pelvis origin, which lies ``PELVIS_FROM_HIP`` (in the pelvis frame)
  from its hip centres; the model's (x_p, y_p) is its hip;
- ankle_angle: the model has no ankle or foot; the foot is written plantigrade (flat,
  ankle_angle = −(φ_p + φ_h − φ_k)) so that it rests on the floor in stance instead of digging in.

Rows are the shooting nodes and cubic Hermite values between them (from q and q̇), so that
OpenSim's linear interpolation is smooth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..measured.gait import PELVIS_FORWARD_OF_TRUNK_DEG
from ..model.kinematics import refine_nodes
from ..model.state import Q
from ..ocp.solution import GaitSolution

COLUMNS = ("time", "pelvis_tilt", "pelvis_tx", "pelvis_ty",
           "hip_flexion_l", "knee_angle_l", "hip_flexion_r", "knee_angle_r",
           "ankle_angle_l", "ankle_angle_r", "lumbar_extension")
PELVIS_FROM_HIP = (0.0707, 0.0661)
"""gait2392's pelvis origin from its hip joint centre, m, forward and up in the pelvis frame (the
hip joints sit at (−0.0707, −0.0661, ±0.0835) in the pelvis)."""


def _columns(q: np.ndarray) -> list[np.ndarray]:
    delta = np.radians(PELVIS_FORWARD_OF_TRUNK_DEG)
    pelvis = q[:, Q.PHI_P] - delta
    c, s = np.cos(pelvis), np.sin(pelvis)
    fx, fy = PELVIS_FROM_HIP
    deg = np.degrees
    shank = [q[:, Q.PHI_P] + q[:, Q.HIP_L] - q[:, Q.KNEE_L], q[:, Q.PHI_P] + q[:, Q.HIP_R] - q[:, Q.KNEE_R]]
    return [deg(pelvis), q[:, Q.XP] + c * fx - s * fy, q[:, Q.YP] + s * fx + c * fy,
            deg(q[:, Q.HIP_L] + delta), -deg(q[:, Q.KNEE_L]), deg(q[:, Q.HIP_R] + delta), -deg(q[:, Q.KNEE_R]),
            -deg(shank[0]), -deg(shank[1]), np.full(len(q), deg(delta))]


def solution_events(sol: GaitSolution) -> dict[str, list[float]]:
    """The gait events of one cycle (s): the right foot strikes at 0 and T2 and the left at T1
    (Section 7.2: phase 1 is right stance); each foot comes off when the other strikes (4.7)."""
    return {"right_foot_strike": [0.0, sol.T2], "left_foot_strike": [sol.T1],
            "right_foot_off": [sol.T1], "left_foot_off": [sol.T2]}


def to_mot(sol: GaitSolution, name: str = "gaitplan", substeps: int = 5) -> str:
    """The ``.mot`` text: angles in degrees, time in s from initial contact of the right foot;
    the gait events as header keys (``right_foot_strike=0,1.1``) that OpenSim keeps as metadata
    and :mod:`solver.measured.mot` reads back."""
    t, q = refine_nodes(sol, substeps)
    data = np.column_stack([t, *_columns(q)])
    head = [name, "version=1", f"nRows={len(data)}", f"nColumns={len(COLUMNS)}", "inDegrees=yes",
            "Coordinates of gait2392 (knee_angle: flexion negative; the ankle is flat, the model has none); one "
            "gait cycle of a gaitplan solution, p: "
            + (", ".join(f"{n} {v:.6g}" for n, v in zip(sol.parameters, sol.p_deg, strict=True)) or "none")
            + f" (deg for angles); T1 {sol.T1:.6g} s; T2 {sol.T2:.6g} s",
            *(f"{k}={','.join(f'{v:.10g}' for v in times)}" for k, times in solution_events(sol).items()),
            "periodic=yes",
            "endheader", "\t".join(COLUMNS)]
    rows = ["\t".join(f"{v:.10g}" for v in r) for r in data]
    return "\n".join(head + rows) + "\n"


@dataclass(frozen=True)
class Motion:
    header: dict[str, str]
    """key=value lines before ``endheader`` (keys stripped)."""
    columns: list[str]
    data: np.ndarray
    lines: tuple[str, ...] = ()
    """The header's other lines (the name, free text)."""


def _split(line: str) -> list[str]:
    return line.split("\t") if "\t" in line else line.split()


def read_mot(text: str) -> Motion:
    """Parse OpenSim's Storage format (``.mot``, ``.sto``): header lines up to ``endheader``,
    then the column labels and rows of numbers, tab- or space-separated."""
    lines = text.splitlines()
    try:
        end = next(i for i, line in enumerate(lines) if line.strip() == "endheader")
    except StopIteration:
        raise ValueError("mot: no 'endheader' line") from None
    header = {k.strip(): v.strip() for k, v in (line.split("=", 1) for line in lines[:end] if "=" in line)}
    if end + 1 >= len(lines):
        raise ValueError("mot: no column labels after 'endheader'")
    columns = [c.strip() for c in _split(lines[end + 1].strip())]
    try:
        data = np.array([[float(v) for v in _split(line.strip())] for line in lines[end + 2:] if line.strip()])
    except ValueError as e:
        raise ValueError(f"mot: a row holds something other than numbers ({e})") from None
    if data.ndim != 2 or data.shape[1] != len(columns):
        raise ValueError(f"mot: rows do not have the {len(columns)} columns of the header")
    return Motion(header, columns, data, tuple(line for line in lines[:end] if "=" not in line))
