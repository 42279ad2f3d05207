"""Following the tool's float while it is engaged.

Once the nose is in a bore or a bucket, the interface holds the tool and the float's stroke
measures, at every control step and with no camera latency, how far the arm is from where the
interface wants it. ``FloatFollower`` moves the arm's goal by a share of the way to where the
stroke puts the interface each step (from where the encoders have the arm, where they are
trusted; else by a share of the stroke, an integrator on it), rate-limited and braked: a gust
that carries the vehicle across at 60 mm/s is followed within a few steps, where a camera fix
lands 0.1 to 0.3 s late.
Along the tool axis it acts only once the plan presses the tool against its stop, and then
holds the float at the planned compression, within a band: the float's breakaway force, not the
arm, keeps the tool seated while the vehicle moves. A float at its free length has not met the
stop yet (or has lost it): how far off the stop is, it cannot tell, so towards it the
goal creeps only at ``free_inward_speed_m_s``, and never with the surge settings below. Where
the tool should push on nothing along its axis (a turn), a load that pushes it back backs the
goal out instead: the float is rigid below its breakaway force, so its stroke does not show
that push.

A float pushed far from where it should be (``surge_stroke_m``: across, or along the axis
beyond its band) means the vehicle is moving faster than the gentle law follows: a gust. The
follower then takes a larger share each step, faster and with less smoothing (``surge_*``), so
that its lag stays inside the float's travel up to gusts of about 0.2 m/s; below that stroke
the gentle law alone acts.
"""

from __future__ import annotations

import dataclasses

import numpy as np

SMOOTHING_SWITCH_SHARE = 0.2
"""Share of the way the smoothing stages' coefficient moves each step towards its setting's."""


@dataclasses.dataclass(frozen=True)
class FloatFollowConfig:
    """Settings of the float follower.

    Attributes:
        gain: Share of the stroke error taken up each control step.
        deadband_m: Lateral stroke below this is left alone (the float is rigid below its
            breakaway force, so a reading this small is noise or friction).
        max_speed_m_s: Fastest the goal may move for the float.
        smoothing_s: Time constant of each of two smoothing stages on the offset.
        axial_band_m: Along the axis, stroke further than this from the planned press is
            corrected.
        contact_compression_m: A float compressed or drawn out less than this along its axis
            is touching nothing there.
        free_inward_speed_m_s: ... and the goal then moves on towards the stop no faster than
            this (an engagement's own approach speed), with the gentle settings: a press the
            plan holds against a stop the nose has not met (the vehicle carrying the interface
            away, or the estimate a few millimetres short) would otherwise drive the arm in at
            the surge speed, and the nose would meet the stop at up to 0.3 m/s.
        free_load_n: Where the tool should push on nothing along its axis (a turn), a load
            pushing it back harder than this backs the goal out: the float is rigid below its
            axial breakaway force, so its stroke does not show such a push.
        load_compliance_m_per_n: ... by this much per newton over ``free_load_n`` (the share
            ``gain`` of it each step).
        surge_stroke_m: A float further than this from where it should be (across its axis, and
            along it past ``axial_band_m`` while a press is held) is followed with the surge
            settings below (the gentle ones lag a 0.2 m/s gust by 60 mm, past the float's
            40 mm stop).
        surge_gain: ... the share of the stroke taken up each step,
        surge_max_speed_m_s: ... the fastest the goal may move,
        surge_smoothing_s: ... and the time constant of each smoothing stage.
        brake_m_s2: The goal moves no faster than it could stop from within the stroke left
            to take up, at this deceleration: at the surge gain the arm, which brakes within
            its acceleration limits, would otherwise run past the centre and the float swing
            to its other stop.
        accel_m_s2: The goal's speed changes by at most this much a second (at least
            ``brake_m_s2``, so that it can always brake as the rule above assumes): the servos
            accelerate each joint within its own limit (about 1.5 m/s^2 at the tool), and a goal
            that jumped to the surge speed in one step (12 m/s^2) was followed joint by joint,
            out of phase, the tool leaving its path by 60 mm across a bore.
    """

    gain: float = 0.08
    deadband_m: float = 0.0005
    max_speed_m_s: float = 0.12
    smoothing_s: float = 0.05
    axial_band_m: float = 0.006
    contact_compression_m: float = 0.003
    free_inward_speed_m_s: float = 0.025
    free_load_n: float = 150.0
    load_compliance_m_per_n: float = 2.5e-5
    surge_stroke_m: float = 0.012
    surge_gain: float = 0.25
    surge_max_speed_m_s: float = 0.4
    surge_smoothing_s: float = 0.02
    brake_m_s2: float = 1.0
    accel_m_s2: float = 2.0

    def __post_init__(self) -> None:
        for name in ("gain", "surge_gain"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise ValueError(f"{name}: expected 0 < {name} <= 1, got {getattr(self, name)}")
        for name in ("deadband_m", "max_speed_m_s", "smoothing_s", "axial_band_m",
                     "contact_compression_m", "free_inward_speed_m_s",
                     "free_load_n", "load_compliance_m_per_n",
                     "surge_stroke_m", "surge_max_speed_m_s", "surge_smoothing_s", "brake_m_s2",
                     "accel_m_s2"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: expected a positive value, got {getattr(self, name)}")
        if self.accel_m_s2 < self.brake_m_s2:
            raise ValueError(f"accel_m_s2: expected >= brake_m_s2 ({self.brake_m_s2}), "
                             f"got {self.accel_m_s2}")  # fmt: skip


class FloatFollower:
    """Accumulates the goal offset that keeps the float centred.

    Args:
        config: Settings.
        dt_s: Control period, seconds.
    """

    def __init__(self, config: FloatFollowConfig, dt_s: float) -> None:
        self.config = config
        self.dt_s = dt_s
        self.offset_base_m = np.zeros(3)
        """The goal's offset so far, shape (3,), metres, base frame."""
        self.surged = False
        """Whether any reading so far was followed with the surge settings (a gust pushed the
        float far across)."""
        self._raw = np.zeros(3)
        self._mid = np.zeros(3)
        self._speed = np.zeros(3)  # of ``_raw``, m/s, base frame
        self._k = 1.0 - np.exp(-dt_s / config.smoothing_s)  # the smoothing stages' share

    def update(
        self,
        stroke_m: np.ndarray,
        R_base_tool: np.ndarray,
        press_m: float | None,
        realised_m: np.ndarray | None = None,
        push_n: float | None = None,
    ) -> np.ndarray:
        """Take one stroke reading.

        Args:
            stroke_m: The float's deflection x, y, z, shape (3,), metres, tool frame.
            R_base_tool: The tool's orientation in the base frame, shape (3, 3).
            press_m: How far the plan now presses the tool past its stop, metres; None while
                the tool should not touch a stop yet (nothing is corrected along the axis).
            realised_m: How far the arm, by its encoders, actually has the tool from its plan,
                shape (3,), metres, base frame; None if not known. With it, the offset is
                moved towards where the stroke puts the interface from where the arm is (the
                encoders plus the stroke), along the axes being corrected, not by the stroke
                alone: an arm that lags its command, or runs on past it, then adds nothing the
                offset integrates, and nothing drags the goal after the arm.
            push_n: Where the tool should push on nothing along its axis, the load pushing it
                back along the axis, N (negative if pulling it on); None elsewhere. Over
                ``free_load_n`` the goal backs out (with ``press_m``'s band, if any).

        Returns:
            The offset, shape (3,), metres, base frame.
        """
        c = self.config
        s = np.asarray(stroke_m, dtype=float)
        err = np.zeros(3)
        active = np.zeros(3, dtype=bool)  # the tool-frame axes corrected this step
        across = float(np.hypot(s[0], s[1]))
        if across > c.deadband_m:
            err[:2] = s[:2]
            active[:2] = True
        creep = 0.0  # the axial shortfall towards a stop the nose has not met (taken slowly)
        if press_m is not None:
            # Hold the planned compression: the float, not the arm, presses the tool on.
            off = s[2] + max(press_m, 0.0)
            if abs(off) > c.axial_band_m:
                err[2] = off - np.sign(off) * c.axial_band_m
                active[2] = True
            if err[2] > 0.0 and abs(s[2]) < c.contact_compression_m:
                creep, err[2], active[2] = err[2], 0.0, False
        if push_n is not None and push_n > c.free_load_n:
            err[2] -= (push_n - c.free_load_n) * c.load_compliance_m_per_n
            active[2] = True
        surge = float(np.linalg.norm(err)) > c.surge_stroke_m
        self.surged = self.surged or surge
        gain = c.surge_gain if surge else c.gain
        speed = c.surge_max_speed_m_s if surge else c.max_speed_m_s
        smoothing = c.surge_smoothing_s if surge else c.smoothing_s
        # A share of the way to the interface (from the arm, or from the goal), rate-limited and
        # braked, then two first-order stages: the readings' noise and quantum steps must not
        # become jerks the arm's limits forbid.
        R = np.asarray(R_base_tool, dtype=float)
        if realised_m is not None:
            # Only along what is corrected: along the path the arm's lag behind its plan is
            # the servo's, not the interface's.
            behind = R.T @ (np.asarray(realised_m, dtype=float) - self._raw)
            err = err + np.where(active, behind, 0.0)
        step = gain * (R @ err)
        limit = speed * self.dt_s
        n = float(np.linalg.norm(step))
        brake = float(np.sqrt(2.0 * c.brake_m_s2 * n / gain)) * self.dt_s
        if brake < limit:
            limit = brake
        if n > limit:
            step *= limit / n
        if creep > 0.0:
            step = step + R[:, 2] * min(c.gain * creep, c.free_inward_speed_m_s * self.dt_s)
        change = step / self.dt_s - self._speed
        most = c.accel_m_s2 * self.dt_s
        size = float(np.linalg.norm(change))
        if size > most:
            change *= most / size
        self._speed = self._speed + change
        self._raw = self._raw + self._speed * self.dt_s
        # The stages' time constant moves between the gentle and the surge settings over a few
        # steps: switched at once, it changed the goal's speed by half in one step (7 m/s^2).
        self._k += SMOOTHING_SWITCH_SHARE * (1.0 - np.exp(-self.dt_s / smoothing) - self._k)
        k = self._k
        self._mid = self._mid + k * (self._raw - self._mid)
        self.offset_base_m = self.offset_base_m + k * (self._mid - self.offset_base_m)
        return self.offset_base_m.copy()
