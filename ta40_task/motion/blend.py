"""The blend that moves a streamed arm onto a corrected joint path without a jump.

When an on-the-fly fix re-solves the rest of a path, the arm is moved from what it was being
commanded onto the new path with a jerk-limited weight ``w`` (0 to 1): the command is
``q_from + w * (q_to - q_from)``. ``blend_weights`` picks the shortest such blend whose
commands, joined to the last ones sent, stay within a share of the joint limits.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ta40_task.kinematics import RobotDescription
from ta40_task.motion.cartesian import blend_profile
from ta40_task.motion.trajectory import JointTrajectory, check_limits

MAX_BLEND_STRETCHES = 12
"""Times a correction's blend is stretched (by ``BLEND_STRETCH``) to keep within the limits."""
BLEND_STRETCH = 1.25
BLEND_LIMIT_SHARE = 0.6
"""Share of each joint limit a correction may first plan to use (the path uses the rest)."""
BLEND_CHECK_SHARE = 0.8
"""Share of each joint limit a correction's blend, or an engaged segment's plan, may use in all
(the float follower's corrections ride on top of it)."""
BLEND_HORIZON_STEPS = 600
"""Steps ahead (10 s at 60 Hz) over which a correction's plan is laid out: past a path's end
its last sample is held, so that a blend can run on there without stopping the arm dead."""


def held(q: np.ndarray, length: int) -> np.ndarray:
    """Joint samples ``q`` (n, 6) extended to ``length`` by holding the last one (``q`` itself
    if it is that long already)."""
    if len(q) >= length:
        return q
    return np.vstack([q, np.repeat(q[-1:], length - len(q), axis=0)])


def blend_model(model: RobotDescription) -> RobotDescription:
    """The model with the limits a blend, or an engaged segment's plan, may use: a share
    (``BLEND_CHECK_SHARE``) of each is kept free for the float follower, which rides on every
    command while the tool is engaged."""
    m = model
    share = BLEND_CHECK_SHARE
    return dataclasses.replace(
        m, qd_max_rad_s=tuple(share * v for v in m.qd_max_rad_s),
        qdd_max_rad_s2=tuple(share * v for v in m.qdd_max_rad_s2),
        qddd_max_rad_s3=tuple(share * v for v in m.qddd_max_rad_s3),
    )  # fmt: skip


def blend_weights(
    q_from: np.ndarray,
    q_to: np.ndarray,
    k: int,
    q_sent: np.ndarray,
    model: RobotDescription,
    dt: float,
    min_duration_s: float,
) -> np.ndarray | None:
    """The blend from path ``q_from`` onto ``q_to`` starting at sample ``k``.

    Args:
        q_from: The path being commanded, (n, 6), rad, one sample per control step.
        q_to: The corrected path, (m, 6), rad (either is held at its end as needed).
        k: The sample (control step) the blend starts at.
        q_sent: The last three commands sent, (3, 6), rad, oldest first: the blend must join
            them smoothly.
        model: The arm's kinematic model (its joint limits).
        dt: Control period, s.
        min_duration_s: The shortest blend, s (``ExecutorConfig.correction_time_s``).

    Returns:
        The weights, one per control step from ``k`` (0 to 1): the shortest blend, from
        ``min_duration_s`` up, whose commands stay within the joint limits; None if even a
        slow one would not (the correction is then dropped).
    """
    # The shortest blend the limits allow for this offset (the blend's speed, acceleration
    # and jerk peak at 2, 8 and 64 times the offset over T, T^2 and T^3), using the share
    # of each limit the path leaves free; then stretched until the commands pass the check.
    delta = np.abs(q_to[k] - q_from[k])
    m = model
    share = BLEND_LIMIT_SHARE
    duration = max(
        min_duration_s,
        float(np.max(2.0 * delta / (share * np.asarray(m.qd_max_rad_s)))),
        float(np.max(np.sqrt(8.0 * delta / (share * np.asarray(m.qdd_max_rad_s2))))),
        float(np.max(np.cbrt(64.0 * delta / (share * np.asarray(m.qddd_max_rad_s3))))),
    )
    limits = blend_model(model)
    for _ in range(MAX_BLEND_STRETCHES):
        w = blend_profile(duration, dt)
        # Past the path's end the loop holds its last sample while the blend runs on.
        n = len(w) + 2
        qf, qt = held(q_from, k + n)[k : k + n], held(q_to, k + n)[k : k + n]
        ww = np.append(w, np.ones(2))[:, None]
        q = np.vstack([q_sent, qf + ww * (qt - qf)])
        qd = np.diff(q, axis=0) / dt
        qdd = np.diff(qd, axis=0) / dt
        t = np.arange(len(qdd)) * dt
        if check_limits(JointTrajectory(t, q[2:], qd[1:], qdd), limits).ok:
            return w
        duration *= BLEND_STRETCH
    return None
