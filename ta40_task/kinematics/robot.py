"""The robot description: DH table, limits and tool, as one frozen, validated object.

The TA-40 nominal values come from the dissertation's Table 1 (DH, millimetres and degrees),
converted to SI here, at the edge. Values the dissertation does not give are chosen and justified
below.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cached_property

import numpy as np

from ta40_task.errors import RobotDescriptionError

N_JOINTS = 6
LIMIT_TOL_RAD = 1e-12
"""Slack on joint limits, so that a configuration at a limit (up to rounding) is within it."""


def _vector6(name: str, values: object) -> tuple[float, ...]:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise RobotDescriptionError(f"{name}: expected 6 numbers, got {values!r}") from exc
    if arr.shape != (N_JOINTS,):
        raise RobotDescriptionError(f"{name}: expected shape (6,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise RobotDescriptionError(f"{name}: expected finite values, got {arr.tolist()}")
    return tuple(float(v) for v in arr)


@dataclasses.dataclass(frozen=True)
class RobotDescription:
    """Kinematic and dynamic limits of a 6-DOF arm in standard DH form.

    The DH convention is ``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` with
    ``theta_i = q_i + theta_offset_i``. All values are SI (metres, radians, seconds).

    Attributes:
        name: Human-readable model name.
        a_m: DH link lengths ``a_1..a_6``, metres.
        d_m: DH link offsets ``d_1..d_6``, metres.
        alpha_rad: DH twists ``alpha_1..alpha_6``, radians.
        theta_offset_rad: Joint zero offsets, radians.
        q_min_rad: Lower joint limits, radians.
        q_max_rad: Upper joint limits, radians.
        qd_max_rad_s: Joint speed limits, rad/s.
        qdd_max_rad_s2: Joint acceleration limits, rad/s^2.
        qddd_max_rad_s3: Joint jerk limits, rad/s^3.
        torque_max_nm: Actuator torque limits, N m (used by the simulator's joint motors).
        T_flange_tool: Pose of the tool frame in DH frame 6 (the flange), shape (4, 4), metres,
            stored as a tuple of rows.
        limits_source: Where the limit values come from, for the record.
        frame_errors: Identified generalized errors of DH frames 0..6 (a calibrated model,
            ``ta40_task.kinematics.calibration``), (7, 6) as a tuple of rows, metres and
            radians; None is the nominal DH model. With errors, ``fk`` follows the error chain
            and ``ik`` refines the analytic solution on it.
    """

    name: str
    a_m: tuple[float, ...]
    d_m: tuple[float, ...]
    alpha_rad: tuple[float, ...]
    theta_offset_rad: tuple[float, ...]
    q_min_rad: tuple[float, ...]
    q_max_rad: tuple[float, ...]
    qd_max_rad_s: tuple[float, ...]
    qdd_max_rad_s2: tuple[float, ...]
    qddd_max_rad_s3: tuple[float, ...]
    torque_max_nm: tuple[float, ...]
    T_flange_tool: tuple[tuple[float, ...], ...] = (
        (1.0, 0.0, 0.0, 0.0),
        (0.0, 1.0, 0.0, 0.0),
        (0.0, 0.0, 1.0, 0.0),
        (0.0, 0.0, 0.0, 1.0),
    )
    limits_source: str = ""
    frame_errors: tuple[tuple[float, ...], ...] | None = None

    def __post_init__(self) -> None:
        for field in (
            "a_m",
            "d_m",
            "alpha_rad",
            "theta_offset_rad",
            "q_min_rad",
            "q_max_rad",
            "qd_max_rad_s",
            "qdd_max_rad_s2",
            "qddd_max_rad_s3",
            "torque_max_nm",
        ):
            object.__setattr__(self, field, _vector6(field, getattr(self, field)))
        q_min, q_max = np.array(self.q_min_rad), np.array(self.q_max_rad)
        bad = np.flatnonzero(q_min >= q_max)
        if bad.size:
            raise RobotDescriptionError(
                f"q_min_rad/q_max_rad: expected q_min < q_max, violated at joint {int(bad[0]) + 1}"
            )
        if np.any(q_max - q_min > 4.0 * math.pi + 1e-12):
            raise RobotDescriptionError("q_min_rad/q_max_rad: expected a range of at most 4*pi")
        for field in ("qd_max_rad_s", "qdd_max_rad_s2", "qddd_max_rad_s3", "torque_max_nm"):
            if min(getattr(self, field)) <= 0.0:
                raise RobotDescriptionError(f"{field}: expected positive values")
        tool = np.asarray(self.T_flange_tool, dtype=float)
        if tool.shape != (4, 4) or not np.all(np.isfinite(tool)):
            raise RobotDescriptionError("T_flange_tool: expected a finite (4, 4) matrix")
        rot = tool[:3, :3]
        if (
            np.abs(rot.T @ rot - np.eye(3)).max() > 1e-9
            or np.linalg.det(rot) < 0
            or np.abs(tool[3] - (0, 0, 0, 1)).max() > 0
        ):
            raise RobotDescriptionError("T_flange_tool: expected a rigid transform (orthonormal R)")
        object.__setattr__(self, "T_flange_tool", tuple(tuple(float(v) for v in r) for r in tool))
        if self.frame_errors is not None:
            eps = np.asarray(self.frame_errors, dtype=float)
            if eps.shape != (7, 6) or not np.all(np.isfinite(eps)):
                raise RobotDescriptionError("frame_errors: expected finite values of shape (7, 6)")
            object.__setattr__(self, "frame_errors", tuple(tuple(float(v) for v in r) for r in eps))

    # Read-only array views, computed once: the dataclass stays hashable and immutable.
    @cached_property
    def a(self) -> np.ndarray:
        """DH ``a``, shape (6,), metres."""
        return _frozen(self.a_m)

    @cached_property
    def d(self) -> np.ndarray:
        """DH ``d``, shape (6,), metres."""
        return _frozen(self.d_m)

    @cached_property
    def alpha(self) -> np.ndarray:
        """DH ``alpha``, shape (6,), radians."""
        return _frozen(self.alpha_rad)

    @cached_property
    def theta_offset(self) -> np.ndarray:
        """Joint zero offsets, shape (6,), radians."""
        return _frozen(self.theta_offset_rad)

    @cached_property
    def q_min(self) -> np.ndarray:
        """Lower joint limits, shape (6,), radians."""
        return _frozen(self.q_min_rad)

    @cached_property
    def q_max(self) -> np.ndarray:
        """Upper joint limits, shape (6,), radians."""
        return _frozen(self.q_max_rad)

    @cached_property
    def tool(self) -> np.ndarray:
        """``T_flange_tool``, shape (4, 4), metres."""
        return _frozen(self.T_flange_tool)

    @cached_property
    def elbow_singular_rad(self) -> float:
        """``q3`` at which the arm is stretched (elbow singularity); the folded one is this - pi."""
        return math.atan2(self.d_m[3], self.a_m[2]) - self.theta_offset_rad[2]

    def with_tool(self, T_flange_tool: np.ndarray) -> RobotDescription:
        """Return a copy with another tool.

        Args:
            T_flange_tool: Pose of the tool in DH frame 6, shape (4, 4), metres.
        """
        return dataclasses.replace(self, T_flange_tool=np.asarray(T_flange_tool, dtype=float))

    @cached_property
    def errors(self) -> np.ndarray | None:
        """``frame_errors`` as an array, (7, 6), or None for the nominal model."""
        return None if self.frame_errors is None else _frozen(self.frame_errors)

    def with_frame_errors(self, eps: np.ndarray | None) -> RobotDescription:
        """Return a copy that is calibrated with generalized errors ``eps``, (7, 6), metres
        and radians (None: the nominal model)."""
        return dataclasses.replace(
            self, frame_errors=None if eps is None else np.asarray(eps, dtype=float)
        )

    def within_limits(self, q: np.ndarray, margin_rad: float = 0.0) -> np.ndarray:
        """Whether joint vectors lie inside the limits shrunk by a margin.

        Args:
            q: Joint positions, shape (..., 6), radians.
            margin_rad: Required clearance from each limit, radians.

        Returns:
            Boolean array, shape (...). A limit holds up to ``LIMIT_TOL_RAD`` of rounding.
        """
        q = np.asarray(q, dtype=float)
        slack = margin_rad - LIMIT_TOL_RAD
        return np.all((q >= self.q_min + slack) & (q <= self.q_max - slack), axis=-1)


def _frozen(values: object) -> np.ndarray:
    arr = np.array(values, dtype=float)
    arr.setflags(write=False)
    return arr


def _deg(*values: float) -> tuple[float, ...]:
    return tuple(math.radians(v) for v in values)


def _mm(*values: float) -> tuple[float, ...]:
    return tuple(v / 1000.0 for v in values)


TA40_LIMITS_SOURCE = (
    "q1 -10..90 deg and elbow-up are the dissertation's operating constraints (ch. 4). "
    "q2..q6 ranges are our choice: they cover every configuration of the dissertation's Tables 2 "
    "and 6 (q2 -3..90, q3 -90..59, q5 28..128 deg) with margin, are typical of a 7-function "
    "hydraulic arm of this class (shoulder pitch ~120 deg, elbow ~170 deg, continuous-type wrist "
    "roll capped at one turn each way for the tool hoses), and keep q3 strictly between the two "
    "elbow singularities (-104.1 and 75.9 deg), which is the elbow-up branch. Speed, acceleration, "
    "jerk and torque limits are our estimates for a 210 kg-at-1.95 m hydraulic arm."
)

TA40 = RobotDescription(
    name="TA-40",
    a_m=_mm(115, 753, 188, 0, 0, 0),
    d_m=_mm(0, 0, 0, 747, 0, 360),
    alpha_rad=_deg(90, 0, 90, -90, 90, 0),
    theta_offset_rad=(0.0,) * 6,
    q_min_rad=_deg(-10, -20, -100, -180, -130, -360),
    q_max_rad=_deg(90, 100, 75, 180, 130, 360),
    qd_max_rad_s=_deg(25, 25, 30, 50, 50, 80),
    qdd_max_rad_s2=_deg(50, 50, 60, 100, 100, 160),
    qddd_max_rad_s3=_deg(250, 250, 300, 500, 500, 800),
    torque_max_nm=(6000.0, 9000.0, 5000.0, 1500.0, 1200.0, 600.0),
    limits_source=TA40_LIMITS_SOURCE,
)
"""The TA-40 nominal model: dissertation Table 1, with alpha_1 = +90 deg as Appendix A needs."""
