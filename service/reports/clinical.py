"""The report's clinical part: each outcome's measures against today's model gait and the
normative set (solver/clinical), the spatiotemporal table, and hip and knee flexion on each
side's own cycle over the normal corridor."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from solver.clinical.assess import ClinicalPicture, of_measured, of_solution, speed_group
from solver.clinical.cycle import PERCENT, SideCycle
from solver.clinical.measures import MEASURES, Change, knee_peak_swing
from solver.clinical.normative import Normal, SpeedGroup, schwartz2008
from solver.clinical.spatiotemporal import G, Spatiotemporal
from solver.model.parameters import SIDES
from solver.model.patient import PatientModel

from .content import OUTCOME_LABELS, ReportInput, true_minus
from .svg import NORMAL_MEAN, STYLES, Band, Series, VLine, line_chart

ROLE_ORDER = ("measured", "preop", "calibrated", "nominal", "best", "worst")
LABELS = OUTCOME_LABELS | {"measured": "measured (mean of the recorded cycles)"}
COMPARED = ("nominal", "best", "worst")
"""The outcomes judged against today's model gait."""
CURVE_WORDS = {"hip_flexion": "hip", "knee_flexion": "knee", "trunk_tilt": "trunk", "pelvic_tilt": "pelvis"}
Y_LABEL = {"hip_flexion": "Flex (+) / Ext (−), °", "knee_flexion": "Flex (+) / Ext (−), °",
           "trunk_tilt": "Ant (+) / Post (−) tilt, °"}


@dataclass
class Clinical:
    """What the clinical part of a report shows; empty when the job has no gait to judge."""

    pictures: dict[str, ClinicalPicture] = field(default_factory=dict)
    group: SpeedGroup | None = None

    @property
    def roles(self) -> list[str]:
        return [k for k in ROLE_ORDER if k in self.pictures]

    @property
    def compared(self) -> list[str]:
        return [k for k in COMPARED if k in self.pictures] if "preop" in self.pictures else []


def clinical(r: ReportInput) -> Clinical:
    """Every outcome of the job (and the measured gait of a calibration) on one speed group: the
    one nearest today's model gait's dimensionless speed."""
    if not r.outcomes or r.type == "switched_gait":
        return Clinical()
    model = PatientModel.from_dict(r.model)
    today = r.outcomes.get("preop") or next(iter(r.outcomes.values()))
    group = speed_group(today, model)
    pics = {k: of_solution(s, model, group) for k, s in r.outcomes.items()}
    if r.measured is not None:
        pics["measured"] = of_measured(r.measured, group)
    return Clinical(pics, group)


def _fmt(v: float | None, digits: int = 1) -> str:
    return "—" if v is None or not math.isfinite(v) else true_minus(f"{v:.{digits}f}")


@dataclass(frozen=True)
class Cell:
    text: str
    flag: bool = False
    """Beyond 2 SD of the normal."""
    marked: bool = False
    """The text carries its own ‡ after each value beyond 2 SD (a left / right pair)."""
    held: bool = False
    """The model holds it at the limit of (7.19) rather than predicts it (solver/clinical/start_limit.py)."""


@dataclass(frozen=True)
class MeasureRow:
    key: str
    """The measure's key in ``ClinicalPicture.values`` (its name and side)."""
    words: str
    measure: str
    """The measure's words without side or unit."""
    side: str | None
    normal: str
    threshold: str
    better: str
    values: dict[str, Cell]
    changes: dict[str, Change]


def held_note(c: Clinical, rows: list[MeasureRow]) -> str:
    """Why the table marks a value §, with each held angle's bound and margin ('' where none is held)."""
    held = []
    for r in rows:
        at = [f"{STYLES[role].short if role in STYLES else role} {_fmt(h.angle_deg)}° = {_fmt(h.bound_deg)}° + "
              f"{_fmt(h.angle_deg - h.bound_deg)}°" for role in c.roles if (h := c.pictures[role].held.get(r.key))]
        if at:
            held.append(f"{r.words.split(' (')[0]} ({', '.join(at)})")
    if not held:
        return ""
    return ("§ not a prediction. The model starts each cycle, at the right foot's contact (the left foot's off), "
            "with each knee's passive reset force at most ε_pass (7.19); its optimum presses against that limit, "
            "a fixed margin inside the knee's virtual bound (the contracture): " + "; ".join(held)
            + ". Such a value moves with the bound degree for degree and is not judged against today (— among the "
            "changes); a range of motion with such an end changes with its other end only.")


def measure_rows(c: Clinical) -> list[MeasureRow]:
    """One row per measure and side, in the order of solver/clinical/measures.py."""
    if not c.pictures:
        return []
    first = c.pictures[c.roles[0]]
    rows = []
    for m in MEASURES:
        for side in (SIDES if m.per_side else (None,)):
            key = m.name + (f"_{side}" if side else "")
            if key not in first.values and not any(key in p.values for p in c.pictures.values()):
                continue
            vals = {k: p.values[key] for k, p in c.pictures.items() if key in p.values}
            some = next(iter(vals.values()))
            n = some.normal
            normal = "—" if n is None else true_minus(f"{n.mean:.0f} ± {n.sd:.0f}" if math.isfinite(n.sd)
                                                     else f"{n.mean:.0f}")
            digits = 2 if m.unit == "m/s" else 1
            cells = {k: Cell(_fmt(v.value, digits), v.beyond_2sd, held=key in c.pictures[k].held)
                     for k, v in vals.items()}
            today = c.pictures.get("preop")
            # A value the model holds (§) is the bound's, today or after: not judged as a change.
            changes = {k: today.changes(c.pictures[k])[key] for k in c.compared
                       if today is not None and key in today.values and key in c.pictures[k].values
                       and key not in today.held and key not in c.pictures[k].held}
            words = m.words + (f", {side}" if side else "") + (f" ({m.unit})" if m.unit != "°" else " (°)")
            # The value alone: the table's note gives each threshold's source once.
            threshold = m.threshold_source.split(" (")[0]
            rows.append(MeasureRow(key, words, m.words, side, normal, threshold, str(m.better), cells, changes))
    return rows


@dataclass(frozen=True)
class TimingRow:
    words: str
    normal: str
    values: dict[str, Cell]


def _cell(values: list[float | None], normal: Normal | None, digits: int) -> Cell:
    """One outcome's value (or left / right values), flagged when any lies beyond 2 SD; in a pair
    each value that does carries its own ‡ (one ‡ after '38.1 / 61.9' read as the right's)."""
    beyond = [normal is not None and v is not None and abs(normal.z(v)) > 2 for v in values]
    if len(values) == 1:
        return Cell(_fmt(values[0], digits), beyond[0])
    return Cell(" / ".join(_fmt(v, digits) + (" ‡" if b else "") for v, b in zip(values, beyond, strict=True)),
                any(beyond), marked=True)


GRAZES_CM = 0.5
"""A swing foot lower than this in mid swing is marked: the model's foot point grazes the floor,
where a real foot, with its toes, would catch (toe drag, tripping)."""


def _clearance(cm: list[float]) -> Cell:
    low = [v < GRAZES_CM for v in cm]
    # (7.22), (7.24c) hold the foot at or above 0 to IPOPT's tolerance: −0.0 is 0
    return Cell(" / ".join(f"{max(v, 0.0):.1f}" + (" (at floor)" if g else "") for v, g in zip(cm, low, strict=True)),
                any(low), marked=True)


def timing_rows(c: Clinical, r: ReportInput) -> list[TimingRow]:
    """Speed, cadence, stride, and per side step length and time, stance, single and double
    support, for the model gaits; normal values of the free-speed group at this child's leg length."""
    pics = {k: p for k, p in c.pictures.items() if p.timing is not None}
    timing = {k: p.timing for k, p in pics.items() if p.timing is not None}
    if not timing:
        return []
    n = schwartz2008()
    free = SpeedGroup.free
    leg = next(iter(timing.values())).leg_length_m
    scale = {"dimensionless_speed": math.sqrt(G * leg), "dimensionless_cadence": 60 * math.sqrt(G / leg),
             "dimensionless_step_length": leg}
    norm = {k: Normal(n.normal(k, free).mean * f, n.normal(k, free).sd * f) for k, f in scale.items()}
    fo, dsup = n.normal("foot_off_percent", free), n.normal("double_support_percent", free)
    ofo, ofc = n.normal("opposite_foot_off_percent", free), n.normal("opposite_foot_contact_percent", free)
    peak_at = n.percent_cycle[int(np.argmax(n.band("knee_flexion", free).mean))]

    def per_side(f: Callable[[SideCycle], float | None], normal: Normal | None,
                 digits: int = 1) -> dict[str, Cell]:
        return {k: _cell([f(p.cycles[sd]) for sd in SIDES], normal, digits) for k, p in pics.items()}

    def each(f: Callable[[Spatiotemporal], float], normal: Normal | None, digits: int) -> dict[str, Cell]:
        return {k: _cell([f(t)], normal, digits) for k, t in timing.items()}

    def ms(v: Normal, digits: int) -> str:
        return f"{v.mean:.{digits}f} ± {v.sd:.{digits}f}"

    ds = n.normal("dimensionless_speed", free)
    stride = Normal(2 * norm["dimensionless_step_length"].mean, 2 * norm["dimensionless_step_length"].sd)
    return [
        TimingRow("walking speed (m/s) = cadence × stride", ms(norm["dimensionless_speed"], 2),
                  each(lambda t: t.speed_m_s, norm["dimensionless_speed"], 2)),
        TimingRow("dimensionless speed v/√(gL)", ms(ds, 2), each(lambda t: t.dimensionless_speed, ds, 2)),
        TimingRow("nearest speed group of the normal children", "—",
                  {k: Cell(n.group_for(t.dimensionless_speed).words) for k, t in timing.items()}),
        TimingRow("cadence (steps/min): what the model predicts", ms(norm["dimensionless_cadence"], 0),
                  each(lambda t: t.cadence_steps_min, norm["dimensionless_cadence"], 0)),
        TimingRow("stride length (m): prescribed, not predicted", ms(stride, 2),
                  each(lambda t: t.stride_length_m, None, 2)),
        TimingRow("step length, left / right (m)", ms(norm["dimensionless_step_length"], 2),
                  {k: _cell([t.step_length_m[sd] for sd in SIDES], norm["dimensionless_step_length"], 2)
                   for k, t in timing.items()}),
        TimingRow("step time, left / right (s)", "—", per_side(lambda cy: cy.step_time_s, None, 2)),
        TimingRow("lowest swing-foot height in mid swing, left / right (cm; below 0.5 the foot is at the floor: a "
                  "real foot would catch — toe drag, trip risk)",
                  "—", {k: _clearance([100 * t.swing_clearance_m[sd] for sd in SIDES]) for k, t in timing.items()}),
        TimingRow("stance, left / right (% of the side's cycle)", ms(fo, 0),
                  per_side(lambda cy: cy.stance_percent, fo)),
        TimingRow("single support, left / right (%)", f"{ofc.mean - ofo.mean:.0f} (from the event means)",
                  per_side(lambda cy: cy.single_support_percent, None)),
        TimingRow("double support in the side's cycle, initial + terminal, left / right (%)", ms(dsup, 0),
                  per_side(lambda cy: cy.double_support_percent, dsup)),
        TimingRow("peak knee flexion in swing at, left / right (% of cycle)", f"{peak_at:.0f} (of the mean curve)",
                  per_side(lambda cy: knee_peak_swing(cy)[1], None)),
        TimingRow("leg length the normals are scaled to (thigh + shank, m)", "—",
                  each(lambda t: t.leg_length_m, None, 2)),
    ]


def clinical_charts(c: Clinical) -> list[str]:
    """Hip and knee flexion of each side on its own cycle (and the model's trunk), every outcome
    in its style, the normal corridor (mean ± 1 SD) beneath, and each outcome's foot off."""
    if not c.pictures or c.group is None:
        return []
    n = schwartz2008()
    out = []
    for curve in ("hip_flexion", "knee_flexion", "trunk_tilt"):
        for side in SIDES:
            series, lines = [], []
            for k in c.roles:
                cyc = c.pictures[k].cycles[side]
                if curve not in cyc.curves:
                    continue
                st = STYLES[k]
                series.append(Series.styled(st.short, PERCENT, cyc.curves[curve], st))
                if cyc.foot_off_percent is not None:
                    lines.append(VLine(cyc.foot_off_percent, f"{st.short} foot off", st.colour, st.dash))
            if not series:
                continue
            fo = n.normal("foot_off_percent", c.group)
            # the speed-matched group's, as the corridor (the spatiotemporal table's normals are at free speed)
            lines.append(VLine(fo.mean, f"normal foot off, {c.group.words} ({fo.mean:.0f} ± {fo.sd:.0f} %)",
                               NORMAL_MEAN, "3 2"))
            bands = [] if curve == "trunk_tilt" else [
                Band("normal ±1 SD", n.percent_cycle, n.band(curve, c.group).mean,
                     n.band(curve, c.group).sd)]
            title = (f"Trunk tilt, {side} cycle" if curve == "trunk_tilt" else
                     f"{side.capitalize()} {CURVE_WORDS[curve]} flexion")
            x_label = f"% of {side} gait cycle from initial contact"
            out.append(line_chart(title, series, x_label,
                                  Y_LABEL[curve], bands=bands, vlines=lines, legend=True))
    return out


def outside_corridor(c: Clinical) -> dict[str, dict[str, float]]:
    """% of each side's cycle where hip or knee flexion lies beyond 2 SD of the normal, per outcome."""
    if c.group is None:
        return {}
    n = schwartz2008()
    out: dict[str, dict[str, float]] = {}
    for k in c.roles:
        for side in SIDES:
            for curve in ("hip_flexion", "knee_flexion"):
                b = n.band(curve, c.group)
                y = c.pictures[k].cycles[side].curves[curve]
                out.setdefault(k, {})[f"{CURVE_WORDS[curve]} {side}"] = 100 * float(
                    np.mean(np.abs(y - b.mean) > 2 * b.sd))
    return out


def clinical_summary(c: Clinical) -> list[str]:
    """One sentence per judged outcome: which measures improve and which worsen against today."""
    out: list[str] = []
    today = c.pictures.get("preop")
    if today is None:
        return out
    rows = measure_rows(c)
    for k in c.compared:
        said = {ch: _grouped([r for r in rows if r.changes.get(k) == ch], k) for ch in Change}
        parts = [f"{ch.value} — {said[ch]}" for ch in Change if said[ch]]
        out.append(f"{LABELS[k][0].upper()}{LABELS[k][1:]}, against today's model gait: " + "; ".join(parts) + ".")
    return out


HEADLINED = {"predict": ("nominal",), "worst_case": ("nominal", "worst"), "best_treatment": ("nominal", "best"),
             "sweep": ("nominal", "worst")}
"""The outcomes whose worsening clinical measures the verdict's box names, per job type."""


def clinical_headline(c: Clinical, job_type: str) -> str:
    """What a reader of the verdict alone must not miss, since the verdict is judged by one
    criterion: the clinical measures that worsen against today's model gait (or move past normal),
    with their values, as planned and in the analysis's answer, or that none does."""
    rows = measure_rows(c)
    parts, none = [], []
    for k in HEADLINED.get(job_type, ()):
        if k not in c.compared:
            continue
        judged = [r for r in rows if k in r.changes]
        worse = [r for r in judged if r.changes[k] == Change.worsens]
        past = [r for r in judged if r.changes[k] == Change.moves_past_normal]
        better = sum(r.changes[k] == Change.improves for r in judged)
        drag = _new_toe_drag(c, k)
        if worse:
            parts.append(f"{LABELS[k]}, {len(worse)} of the {len(judged)} clinical measures "
                         f"{'worsens' if len(worse) == 1 else 'worsen'} against today's model gait "
                         f"({_valued(worse, k)}) and {_n(better, 'improves', 'improve')}"
                         + (f"; {_n(len(past), 'moves', 'move')} past normal ({_valued(past, k)})" if past else "")
                         + drag)
        elif past:
            parts.append(f"{LABELS[k]}, none of the {len(judged)} clinical measures worsens, but "
                         f"{_n(len(past), 'moves', 'move')} past normal, an over-correction ({_valued(past, k)}), "
                         f"and {_n(better, 'improves', 'improve')}" + drag)
        elif drag:
            parts.append(f"{LABELS[k]}, none of the {len(judged)} clinical measures worsens and "
                         f"{_n(better, 'improves', 'improve')}" + drag)
        elif judged:
            none.append(f"{LABELS[k]}: {_n(better, 'improves', 'improve')}")
    if parts:
        calm = "; ".join(f"{x}, none worsens" for x in none)
        return (f"{calm[:1].upper()}{calm[1:]}. But " if none else "But ") + "; ".join(parts) + "."
    return (f"No clinical measure worsens by more than its threshold against today's model gait "
            f"({'; '.join(none)}).") if none else ""


def _new_toe_drag(c: Clinical, role: str) -> str:
    """'; the left swing foot now at the floor in mid swing (toe drag: 3.8 → 0.0 cm)', where a swing
    foot clear of the floor today is not in the outcome (the spatiotemporal table's mark)."""
    before, after = c.pictures.get("preop"), c.pictures.get(role)
    today, then = (before.timing if before else None), (after.timing if after else None)
    if today is None or then is None:
        return ""
    cm = {sd: (100 * today.swing_clearance_m[sd], 100 * then.swing_clearance_m[sd]) for sd in SIDES}
    new = [f"{sd} {_fmt(a)} → {_fmt(max(b, 0.0))} cm" for sd, (a, b) in cm.items() if a >= GRAZES_CM > b]
    if not new:
        return ""
    feet = f"the {new[0].split()[0]} swing foot" if len(new) == 1 else "both swing feet"
    return f"; {feet} now at the floor in mid swing, a trip risk (lowest height {', '.join(new)})"


def _n(k: int, one: str, many: str) -> str:
    """'none improves', '1 improves', '3 improve'."""
    return f"none {one}" if k == 0 else f"{k} {one if k == 1 else many}"


def _valued(rows: list[MeasureRow], role: str) -> str:
    """'walking speed 0.73 → 0.62 m/s; peak knee flexion in swing left 29.2 → 12.8°, right 27.3 → 12.0°':
    each measure with today's and the outcome's values, side by side."""
    by: dict[str, list[str]] = {}
    for r in rows:
        unit = r.words.rsplit("(", 1)[-1].rstrip(")")
        v = (f"{r.values['preop'].text} → {r.values[role].text} {unit}".replace(" °", "°")
             if "preop" in r.values and role in r.values else "")
        by.setdefault(r.measure.split(" (")[0], []).append(" ".join(x for x in (r.side or "", v) if x))
    return "; ".join(m + (" " + ", ".join(x for x in vs if x) if any(vs) else "") for m, vs in by.items())


def _grouped(rows: list[MeasureRow], role: str) -> str:
    """'walking speed 1.14 → 0.85 m/s, knee flexion at initial contact (left and right)': the
    values of measures without sides, the sides joined for the others."""
    sides: dict[str, list[str]] = {}
    values: dict[str, str] = {}
    for r in rows:
        name = r.measure.split(" (")[0]
        sides.setdefault(name, []).extend([r.side] if r.side else [])
        if r.side is None and "preop" in r.values and role in r.values:
            unit = r.words.rsplit("(", 1)[-1].rstrip(")")
            values[name] = f" {r.values['preop'].text} → {r.values[role].text} {unit}".replace(" °", "°")
    return ", ".join(m + values.get(m, "") + (f" ({' and '.join(s)})" if s else "") for m, s in sides.items())
