"""``.bioMod`` files for biorbd from a :class:`PatientModel` (Tables 7.2–7.3, Fig. 7.7).

The plane is x–y with gravity (0, −9.81, 0). Generalized coordinates are (7.15):
q = (x_p, y_p, φ_p, φ_h,l, φ_k,l, φ_h,r, φ_k,r). The shank frames are turned by π about y so
that a positive knee angle is flexion with the foot behind the knee (docs/model_choices.md).
"""

from __future__ import annotations

import math

from .patient import PatientModel, Segment


def _segment(
    name: str, s: Segment, parent: str | None, rt: str, dofs: str, flip_x: bool = False
) -> str:
    i = s.inertia
    com_x = -s.com[0] if flip_x else s.com[0]
    lines = [f"segment {name}"]
    if parent:
        lines.append(f"    parent {parent}")
    lines += [
        f"    RT {rt}",
        dofs,
        f"    mass {s.mass!r}",
        f"    com {com_x!r} {s.com[1]!r} 0",
        "    inertia",
        f"        {i!r} 0 0",
        f"        0 {i!r} 0",
        f"        0 0 {i!r}",
        "endsegment",
    ]
    return "\n".join(lines)


def biomod(model: PatientModel, contact: str | None) -> str:
    """The bioMod text; ``contact`` is 'left', 'right' or None (the foot fixed to the ground)."""
    if contact not in ("left", "right", None):
        raise ValueError(f"contact: must be 'left', 'right' or None, got {contact!r}")
    parts = ["version 4", "gravity 0 -9.81 0", ""]
    parts.append(
        _segment("Pelvis", model.upper_body, None, "0 0 0 xyz 0 0 0", "    translations xy\n    rotations z")
    )
    for side, z in (("left", model.hip_offset), ("right", -model.hip_offset)):
        cap = side.capitalize()
        thigh: Segment = getattr(model, f"thigh_{side}")
        shank: Segment = getattr(model, f"shank_{side}")
        parts.append(
            _segment(f"{cap}Thigh", thigh, "Pelvis", f"0 0 0 xyz 0 0 {z!r}", "    rotations z")
        )
        parts.append(
            _segment(
                f"{cap}Shank",
                shank,
                f"{cap}Thigh",
                f"0 {math.pi!r} 0 xyz 0 {-thigh.length!r} 0",
                "    rotations z",
                flip_x=True,
            )
        )
        # De Leva's shank length as the foot point (docs/model_choices.md); fixed to the shank.
        parts.append(
            f"marker {cap}Foot\n    parent {cap}Shank\n    position 0 {-shank.length!r} 0\nendmarker"
        )
        if contact == side:
            parts.append(
                f"contact {cap}FootContact\n    parent {cap}Shank\n"
                f"    position 0 {-shank.length!r} 0\n    axis xy\nendcontact"
            )
    return "\n".join(parts) + "\n"
