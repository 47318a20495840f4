"""The thesis's own Table 8.1, printed beside ours: maximum |joint torque| [N m] and |joint speed|
[rad/s] of the leg joints during forward walking, per low-level policy (thesis section 8.3)."""

from __future__ import annotations

from footsteps.evaluation.joints import LEGS, QUANTITIES, TABLE_JOINTS

# (low-level policy, quantity, leg): the seven joint columns in TABLE_JOINTS order.
_ROWS = {
    ("General", "torque", "Left"): (170.91, 17.86, 82.61, 68.18, 69.89, 11.30, 9.11),
    ("General", "torque", "Right"): (101.17, 37.96, 77.26, 36.10, 83.12, 7.43, 3.90),
    ("Locomotion", "torque", "Left"): (140.13, 30.24, 118.57, 48.75, 87.12, 12.69, 9.02),
    ("Locomotion", "torque", "Right"): (152.90, 44.60, 71.69, 29.25, 94.24, 18.58, 3.74),
    ("None", "torque", "Left"): (300.00, 200.00, 200.00, 87.25, 120.00, 47.78, 20.00),
    ("None", "torque", "Right"): (300.00, 200.00, 200.00, 103.82, 120.00, 50.00, 20.00),
    ("General", "speed", "Left"): (4.28, 1.58, 1.07, 9.07, 2.93, 1.62, 4.27),
    ("General", "speed", "Right"): (2.75, 2.01, 0.83, 4.85, 2.69, 3.76, 5.52),
    ("Locomotion", "speed", "Left"): (3.65, 2.62, 1.05, 7.84, 6.26, 2.89, 5.56),
    ("Locomotion", "speed", "Right"): (4.40, 2.76, 1.43, 6.71, 2.80, 2.90, 3.30),
    ("None", "speed", "Left"): (11.48, 20.37, 9.82, 11.21, 14.43, 14.44, 18.84),
    ("None", "speed", "Right"): (11.40, 19.98, 11.00, 7.66, 12.94, 16.81, 18.74),
}


def thesis_block(label: str) -> dict | None:
    """The thesis's Table 8.1 block of a low-level policy label (report.ARCH_LABELS: General,
    Locomotion, None), in the layout of joints.joint_extremes; None for another label."""
    if not any(key[0] == label for key in _ROWS):
        return None
    return {
        quantity: {leg: dict(zip((c for c, _ in TABLE_JOINTS), _ROWS[(label, quantity, leg)])) for leg, _ in LEGS}
        for quantity, _ in QUANTITIES
    }
