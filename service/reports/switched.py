"""The report of a ``switched_gait`` job: the free-phase walk of Section 7.1 (Figs. 7.3–7.5)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..job_results import SwitchedResult
from .svg import OKABE_ITO, Series, line_chart

_MODE_WORDS = {1: "left foot down", 2: "right foot down"}
_COORDS = (("head position x_h", 0, "m", 1.0), ("head height y_h", 1, "m", 1.0),
           ("left leg angle φ_l", 2, "deg", 180 / math.pi), ("right leg angle φ_r", 3, "deg", 180 / math.pi))


def switched_verdict(res: SwitchedResult, state: str) -> str:
    """The first sentence: how far, how long, how many steps, and how binary the modes ended."""
    seq = ", ".join(_MODE_WORDS.get(m, str(m)) for m in res.get("mode_sequence", []))
    c = res.get("checks") or {}
    if state != "succeeded" or res.get("status") != "success":
        why = res.get("reason") or "no reason recorded"
        return f"The free-phase walk was not found: {why}."
    binary = max(res["max_fractional_alpha"], res["max_fractional_theta"])
    return (f"The walker walks {c.get('x_h_end_m', math.nan):.2f} m in {res['t_f']:.2f} s with {res['steps']} steps "
            f"({seq}; {res['switches']} switches, each an impact); after {res['homotopy_iterations']} homotopy "
            f"iterations the modes are binary within {binary:.1e}.")


def _steps(grid: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A piecewise-constant value per interval as a step line (each grid point twice)."""
    x = np.repeat(grid, 2)[1:-1]
    return x, np.repeat(values, 2)


def switched_charts(res: SwitchedResult) -> dict[str, list[str]]:
    """Fig. 7.4 (modes α and indicators θ), Fig. 7.3 (coordinates; velocities with the jumps),
    the controls, and Fig. 7.5 (the deviation from binary per homotopy iteration)."""
    tr = res.get("trajectory")
    if not tr or not tr["grid"]:
        return {}
    T = float(tr["t_f"])
    t = np.asarray(tr["grid"]) * T
    A, TH = np.asarray(tr["alpha"]), np.asarray(tr["theta"])
    before, after = np.asarray(tr["states"]), np.asarray(tr["states_after"])
    # Before and after each grid point: a jump shows as a vertical step at the switch.
    tt = np.repeat(t, 2)
    xs = np.empty((2 * len(t), before.shape[1]))
    xs[0::2], xs[1::2] = before, after
    lab = "time (s)"
    modes = [line_chart(f"α_{j + 1}: {_MODE_WORDS[j + 1]}", [Series(f"α_{j + 1}", *_steps(t, A[:, j]), col)],
                        lab, "indicator") for j, col in ((0, OKABE_ITO["blue"]), (1, OKABE_ITO["orange"]))]
    names = ("θ_12: left → right", "θ_21: right → left") if TH.shape[1] == 2 else tuple(
        f"θ_{k + 1}" for k in range(TH.shape[1]))
    modes += [line_chart(name, [Series(name, t[1:-1], TH[:, k], OKABE_ITO["bluish_green"])], lab,
                         "switch indicator") for k, name in enumerate(names)]
    coords = [line_chart(title, [Series(title, tt, xs[:, i] * f, OKABE_ITO["blue"])], lab, unit)
              for title, i, unit, f in _COORDS]
    vels = [line_chart(f"{title}, velocity", [Series(title, tt, xs[:, 4 + i] * f, OKABE_ITO["vermillion"])], lab,
                       f"{unit}/s") for title, i, unit, f in _COORDS]
    u = np.asarray(tr["controls"])
    controls = [line_chart(f"torque u_{j + 1} ({side} leg)", [Series(f"u_{j + 1}", t, u[:, j], OKABE_ITO["black"])],
                           lab, "N·m") for j, side in ((0, "left"), (1, "right"))]
    its = res.get("iterations") or []
    k = list(range(1, len(its) + 1))
    def log10(v: float) -> float:
        return math.log10(max(v, 1e-16))

    fig75 = [line_chart("distance from binary (Fig. 7.5)", [
        Series("max min(a, 1 − a)", k, [log10(i["max_fractional_alpha"]) for i in its], OKABE_ITO["blue"]),
        Series("max min(θ, 1 − θ)", k, [log10(i["max_fractional_theta"]) for i in its], OKABE_ITO["bluish_green"])],
        "homotopy iteration k", "log₁₀ max min(v, 1 − v)", legend=True)] if its else []
    return {"modes": modes, "coordinates": coords, "velocities": vels, "controls": controls, "homotopy": fig75}


def mode_table(res: SwitchedResult) -> list[dict[str, Any]]:
    """One row per stance phase: mode, start, end and duration in seconds."""
    tr = res.get("trajectory")
    if not tr or not tr["grid"]:
        return []
    t = np.asarray(tr["grid"]) * float(tr["t_f"])
    modes = tr["modes"]
    rows, start = [], 0
    for i in range(1, len(modes) + 1):
        if i == len(modes) or modes[i] != modes[start]:
            rows.append({"mode": modes[start], "words": _MODE_WORDS.get(modes[start], ""), "start_s": t[start],
                         "end_s": t[i], "duration_s": t[i] - t[start]})
            start = i
    return rows
