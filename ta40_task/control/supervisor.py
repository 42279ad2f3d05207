"""The supervisor: go, hold, back off, retry or abort, from what the arm senses.

Pure logic over readings and fixes, so that tests drive it without a simulator. The executor
asks it two questions:

- **Before entering** a funnel or bucket (``Supervisor.entry``): is the base estimate fresh and
  certain, and is the base drifting slowly enough that the on-the-fly corrections keep the nose
  inside the capture? Otherwise the arm holds in free water, re-localising, within a budget.
- **While engaged** (``EngagementMonitor.update``, every control step): do the float's stroke
  and the wrist load stay in the band the plan expects? It backs off at once when the load or
  the lateral stroke grows past its limit, when the nose stops advancing (the float takes up
  the arm's advance short of the seat), or when a fix jumps.
- **With the tool held on its stop** (``SeatCheck``): do the cameras put the nose where the
  CAD has the stop? The seat is a reference that the vehicle's drift does not move, so a
  disagreement is the camera-to-flange calibration's (a knocked mount); no new entry is made
  on it (``Supervisor.calibration_doubt``).

Limits are set well inside what damages the site (1.5 kN) and what the float can take (its
travel): a back-off needs room to act.

Every decision is logged (``Supervisor.log``) with its time, phase and reason.
"""

from __future__ import annotations

import collections
import dataclasses
import enum
import math

import numpy as np

from ta40_task.control.sea_state import SeaState
from ta40_task.robot_interface import ToolReading

CLOSING_MIN_SPAN_S = 0.03
"""Shortest span (about two control steps) a closing rate is taken over: the stroke's noise and
resolution make a single step's difference meaningless."""


class Decision(str, enum.Enum):
    """What the supervisor tells the executor to do."""

    GO = "go"
    """Carry on."""
    HOLD = "hold"
    """Wait in free water, re-localising."""
    BACK_OFF = "back_off"
    """Leave the interface along its axis, now."""
    RETRY = "retry"
    """From the stand-off, try the engagement again."""
    ABORT = "abort"
    """Stop the task with the arm clear of the panel."""


class Phase(str, enum.Enum):
    """Where in the program the arm is."""

    SURVEY = "survey"
    TRANSIT = "transit"
    APPROACH = "approach"
    HOLD = "hold"
    ENGAGE = "engage"
    TURN = "turn"
    RETREAT = "retreat"
    CAMERAS = "cameras"
    """A camera's frame was unusable (black, or frozen while the arm moved): no fix from it."""


@dataclasses.dataclass(frozen=True)
class SupervisorConfig:
    """The supervisor's rules.

    Attributes:
        entry_max_fix_age_s: Enter only on an estimate at most this old.
        entry_max_sigma_m: Enter only if the estimate places the working point to this (1 sigma).
        entry_max_drift_m_s: Enter only if the working point, seen from the base, moves slower
            than this (from the fixes). The on-the-fly corrections follow a steady drift (they
            extrapolate it) but lag a change of it by about 0.6 s; station keeping stays under
            about 15 mm/s, a current gust reaches 40 to 65 mm/s.
        drift_window_s: The drift speed is fitted over the fixes of this last window.
        drift_min_fixes: ... and needs at least this many of them.
        hold_budget_s: Longest wait before an entry; then the attempt is given up.
        force_limit_n: Back off when the wrist load exceeds this (the float yields at 400 N
            axially, so a press reads about that; the site is damaged at 1.5 kN).
        lateral_force_limit_n: Back off when the load across the tool axis exceeds this (the
            float yields at 60 N across: more means its stroke has run out, or a tilt jams).
        lateral_stroke_limit_m: Back off when the float is pushed this far across (of 40 mm).
        stall_stroke_m: Back off when the float has taken up this much more of the arm's
            advance than the plan expects (the nose stopped short of the seat).
        compression_limit_m: Back off when the float's compression, run on at its present
            rate for ``stop_time_s``, would pass this (of its 40 mm): the arm must have stopped
            before the float's hard stop, whatever the plan expects. A surge of the vehicle
            towards the panel compresses it at up to 45 mm/s on top of the arm's advance.
        stop_time_s: ... the look-ahead: about the time the arm takes to stop from an
            engagement's speeds.
        rate_window_s: The compression's rate is taken over this last window of readings.
        seated_min_compression_m: At the end of a line that presses on past its pose (a hot
            stab's seat), a float compressed less than this has met no stop: the nose is short
            of the seat (the estimate put it deeper), so the tool is not seated; back off.
        fix_jump_m: Back off when an engaged fix moves the working point this far from where
            the estimate had it (the base surged, or the fix is wrong).
        joint_error_rad: A joint whose encoder reads this far from its command, a control step
            after it, does not follow (a servo that lags, an encoder that jumps or sticks): the
            executor backs off if engaged, else stops. Healthy joints stay within 10 mrad.
        free_water_load_n: Holding in free water before an entry, a load over this means the
            vehicle has thrown the tool onto the interface: back off.
        free_water_stroke_m: Likewise, a float pushed further than this.
        encoder_jump_rad: An encoder reading that moves this far in one control step jumped
            (no joint moves that fast): the encoders are then not trusted to stop the arm on.
        seat_axial_m: A tool held on its stop (a hot stab on its bore's bottom) that at least
            half its fixes there put further than this from the stop along the axis shows a
            camera-to-flange calibration that no longer holds. With a sound mount the cameras
            put it within 1.19 mm (137 calm seats: hot stabs of seeds 7000 to 7039 and 9900 to
            9999; the nose itself sits within 0.7 mm of the drawn bottom), and within 1.09 mm
            in gusts (94 seats, seeds 8800 to 8899).
        seat_lateral_m: Likewise across the axis, from the axis: the stab's nose sits up to
            3.2 mm off it (its body's clearance, and the float's tilt); the same seats put it
            within 3.25 mm calm and 3.59 mm in gusts. (A 3 mm, 0.3 degree knock before the seat
            crossed one limit or the other in 28 of 40, seeds 7000 to 7039.)
        seat_min_fixes: The seat is judged once this many fixes have seen the tool on it.
        sea_memory_s: The sea state (``control.sea_state``) is read from the fixes of this last
            while.
        sea_calm_m_s: Speeds of the working point up to this are station keeping and fix
            noise; a faster peak is a gust.
        sea_max_gap_s: Fixes further apart than this give no speed (a gust's peak would be
            averaged away).
        sea_separation_s: Speeds above calm less than this apart in time are one gust.
        sea_survivable_m_s: Gusts faster than this are more than an engagement survives: the
            arm does not go in, and backs off if engaged. The float follower's lag at speed v is
            v (dt / gain + 2 smoothing) = 0.31 s v with its defaults (``FloatFollowConfig``):
            31 mm at 0.10 m/s, past the back-off's 25 mm stroke and short of the float's 40 mm
            stop. (With the gate off, surge gusts of 120 mm, 126 mm/s at their peak, damaged 0
            of 10 episodes of ``hot_stab_surge``, and 160 mm gusts 4 of 10, seeds 7200: the
            float ran out of stroke across the axis.)
        sea_watch_s: Before the arm first moves towards the panel it watches the sea from the
            survey pose until it has seen ``sea_min_gusts`` gusts or this long, re-localising:
            a gust's effect must be seen before the tool is near.
        sea_min_gusts: ... the gusts that make the estimate (their median speed) worth trusting.
        sea_hold_budget_s: Longest wait (watch included) for a survivable sea
            before the task is aborted (cause ``sea_state``).
        sea_abort_factor: Gusts this many times faster than the survivable, seen in
            ``sea_min_gusts`` whole gusts, abort at once: no lull will do, and the arm is safer
            gone than holding at the stand-off.
        sea_retries: Retries of a back-off in a gusty sea (a gust seen), beyond the program's
            own.
    """

    entry_max_fix_age_s: float = 1.2
    entry_max_sigma_m: float = 0.002
    entry_max_drift_m_s: float = 0.025
    drift_window_s: float = 3.0
    drift_min_fixes: int = 3
    hold_budget_s: float = 30.0
    force_limit_n: float = 900.0
    lateral_force_limit_n: float = 350.0
    lateral_stroke_limit_m: float = 0.025
    stall_stroke_m: float = 0.012
    compression_limit_m: float = 0.034
    stop_time_s: float = 0.25
    rate_window_s: float = 0.1
    seated_min_compression_m: float = 0.003
    fix_jump_m: float = 0.020
    joint_error_rad: float = 0.02
    free_water_load_n: float = 150.0
    free_water_stroke_m: float = 0.003
    encoder_jump_rad: float = 0.03
    seat_axial_m: float = 0.0015
    seat_lateral_m: float = 0.004
    seat_min_fixes: int = 2
    sea_memory_s: float = 120.0
    sea_calm_m_s: float = 0.04
    sea_max_gap_s: float = 1.2
    sea_separation_s: float = 3.0
    sea_survivable_m_s: float = 0.10
    sea_watch_s: float = 40.0
    sea_min_gusts: int = 3
    sea_hold_budget_s: float = 60.0
    sea_abort_factor: float = 1.5
    sea_retries: int = 4

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"{f.name}: expected a positive number, got {v!r}")


@dataclasses.dataclass(frozen=True)
class Verdict:
    """A decision with its reason (empty for ``GO``)."""

    decision: Decision
    reason: str = ""


GO = Verdict(Decision.GO)


@dataclasses.dataclass(frozen=True)
class LoggedDecision:
    """One entry of the supervisor's log.

    Attributes:
        time_s: When, seconds since the episode started.
        phase: Where in the program.
        decision: What was decided.
        reason: Why.
    """

    time_s: float
    phase: Phase
    decision: Decision
    reason: str

    def to_json(self) -> dict:
        return {"t_s": self.time_s, "phase": self.phase.value,
                "decision": self.decision.value, "reason": self.reason}  # fmt: skip


def drift_velocity(
    t_s: np.ndarray, p_base: np.ndarray, now_s: float, window_s: float, min_fixes: int
) -> np.ndarray | None:
    """The working point's velocity seen from the base, fitted to recent fixes.

    Args:
        t_s: Capture times of the fixes, shape (n,), seconds.
        p_base: Where each fix put the working point in the base frame, shape (n, 3), metres.
        now_s: The time now, seconds.
        window_s: Only fixes captured in the last ``window_s`` count.
        min_fixes: Fewer fixes than this (or spanning under a quarter of the window) give None.

    Returns:
        The least-squares velocity, shape (3,), m/s, or None.
    """
    t = np.asarray(t_s, dtype=float)
    p = np.asarray(p_base, dtype=float).reshape(-1, 3)
    keep = t >= now_s - window_s
    t, p = t[keep], p[keep]
    if len(t) < min_fixes or t.max() - t.min() < 0.25 * window_s:
        return None
    tc = t - t.mean()
    return (tc[:, None] * (p - p.mean(axis=0))).sum(axis=0) / float((tc**2).sum())


class Supervisor:
    """Decides go / hold / back off / retry / abort for one execution, and logs it.

    Args:
        config: The rules.
        retries: How many times an engagement may be retried after a back-off (the task file's).
    """

    def __init__(self, config: SupervisorConfig, retries: int) -> None:
        if retries < 0:
            raise ValueError(f"retries: expected >= 0, got {retries}")
        self.config = config
        self.retries = retries
        self.retries_used = 0
        """Retries used over the whole execution."""
        self._step_retries = 0
        self._sea_retries = 0
        self.log: list[LoggedDecision] = []
        self.encoders_trusted = True
        """False once an encoder reading has jumped: the arm is then stopped on its last
        command, never on what the encoders say."""
        self.seat_checks: list[SeatCheck] = []
        """Every seat judged in this execution, oldest first (``new_seat_check``)."""

    def new_seat_check(self, interface: str, stop_depth_m: float) -> SeatCheck:
        """A check of the seat of ``interface`` (its stop ``stop_depth_m`` behind the mouth)
        for one engagement, kept in ``seat_checks``."""
        check = SeatCheck(self.config, interface, stop_depth_m)
        self.seat_checks.append(check)
        return check

    @property
    def calibration_doubt(self) -> str:
        """Why the camera-to-flange calibration is no longer trusted (a seat the cameras put
        off its stop), or empty: no interface is then entered again."""
        return next((c.doubt for c in self.seat_checks if c.doubt), "")

    def note(self, time_s: float, phase: Phase, verdict: Verdict) -> Verdict:
        """Log a decision (every one but a plain ``GO``) and pass it on."""
        if verdict.decision is not Decision.GO or verdict.reason:
            self.log.append(LoggedDecision(time_s, phase, verdict.decision, verdict.reason))
        return verdict

    def entry(
        self,
        now_s: float,
        last_fix_s: float | None,
        sigma_m: float | None,
        drift_m_s: np.ndarray | None,
        held_s: float,
        view_occluded: bool = False,
    ) -> Verdict:
        """Whether to enter the interface now.

        Args:
            now_s: The time now, seconds.
            last_fix_s: Capture time of the last accepted fix, or None.
            sigma_m: The estimate's 1-sigma placing of the working point, metres, or None.
            drift_m_s: The working point's drift velocity from the fixes, shape (3,), or None
                (too few fixes to tell).
            held_s: Time already spent holding for this entry.
            view_occluded: The last fix found the interface's view occluded (something in
                front of it: ``ta40_task.vision.occlusion``); the tool waits for it to pass.

        Returns:
            ``GO``, ``HOLD`` with what is missing, or ``ABORT`` once the hold budget is spent,
            or at once if the camera mount is doubted (``calibration_doubt``): the tool would
            miss any interface by as much.
        """
        if self.calibration_doubt:
            why = f"not entered: {self.calibration_doubt}; recalibrate the cameras"
            return Verdict(Decision.ABORT, why)
        c = self.config
        why = []
        if last_fix_s is None or now_s - last_fix_s > c.entry_max_fix_age_s:
            why.append("estimate too old")
        if sigma_m is None or sigma_m > c.entry_max_sigma_m:
            why.append("estimate too uncertain")
        if drift_m_s is None:
            why.append("drift speed unknown")
        else:
            speed = float(np.linalg.norm(drift_m_s))
            if speed > c.entry_max_drift_m_s:
                why.append(f"base drifting at {1e3 * speed:.0f} mm/s")
        if view_occluded:
            why.append("the interface's view occluded")
        if not why:
            return GO
        if held_s >= c.hold_budget_s:
            return Verdict(Decision.ABORT, f"held {held_s:.0f} s: " + ", ".join(why))
        return Verdict(Decision.HOLD, ", ".join(why))

    def tracking(
        self, q_cmd: np.ndarray, q_read: np.ndarray, q_read_before: np.ndarray | None
    ) -> Verdict:
        """Whether the joints follow their commands; an encoder that moved further in one
        control step than a joint can leaves the encoders untrusted (``encoders_trusted``).

        Args:
            q_cmd: The last command, shape (6,), radians.
            q_read: The encoders a control step after it, shape (6,), radians.
            q_read_before: The encoders a control step before ``q_read``, shape (6,), radians;
                None at the start of a motion (readings further apart say nothing of a jump).

        Returns:
            ``GO``, or ``BACK_OFF`` naming the worst joint.
        """
        q_read = np.asarray(q_read, dtype=float)
        if q_read_before is not None and (
            np.abs(q_read - np.asarray(q_read_before, dtype=float)).max()
            > self.config.encoder_jump_rad
        ):
            self.encoders_trusted = False
        err = np.abs(q_read - np.asarray(q_cmd, dtype=float))
        j = int(np.argmax(err))
        if err[j] > self.config.joint_error_rad:
            why = f"joint {j + 1} does not follow its command ({1e3 * err[j]:.0f} mrad)"
            return Verdict(Decision.BACK_OFF, why)
        return GO

    def new_step(self) -> None:
        """A program's next step begins: it has its own ``retries``."""
        self._step_retries = 0
        self._sea_retries = 0

    def after_back_off(self, reason: str, sea: SeaState | None = None) -> Verdict:
        """After a back-off to the stand-off: retry while the step has retries left, or, in a
        gusty sea (``sea``, from the fixes: a gust seen), while it has sea retries left; else
        abort. Whether the sea then allows the next approach is the stand-off watch's
        (``sea_watch``)."""
        c = self.config
        gusty = sea is not None and (sea.gusts > 0 or sea.current_m_s > 0.0)
        if self._step_retries < self.retries:
            self._step_retries += 1
        elif gusty and self._sea_retries < c.sea_retries:
            self._sea_retries += 1
        else:
            return Verdict(Decision.ABORT, f"{reason}; no retries left")
        self.retries_used += 1
        why = f"attempt {self._step_retries + self._sea_retries + 1}: after {reason}"
        if self._sea_retries:
            why += f" (a gusty sea, {_speed(sea)}: a sea retry)"
        return Verdict(Decision.RETRY, why)

    def sea_watch(self, sea: SeaState, held_s: float, first: bool) -> Verdict:
        """Whether the arm may leave the stand-off for an approach, from the sea state.

        Args:
            sea: The sea state from the fixes so far.
            held_s: Time already spent watching at the stand-off for this approach, seconds.
            first: The first approach of the run: the sea must have been watched first
                (``sea_min_gusts`` whole gusts seen, or ``sea_watch_s``).

        Returns:
            ``GO``; ``HOLD`` while the watch is short, or the gusts (or the one going on) are
            faster than ``sea_survivable_m_s``; ``ABORT`` (its reason starts ``sea state``)
            once ``sea_hold_budget_s`` is spent, or at once for gusts ``sea_abort_factor``
            times too fast.
        """
        c = self.config
        why = ""
        fast = max(sea.gust_speed_m_s, sea.current_m_s)
        if fast > c.sea_survivable_m_s:
            why = (f"sea state: gusts faster than the {1e3 * c.sea_survivable_m_s:.0f} mm/s an "
                   "engagement survives")  # fmt: skip
        elif first and sea.gusts < c.sea_min_gusts and sea.observed_s < c.sea_watch_s:
            why = (f"watching the sea ({sea.gusts} of {c.sea_min_gusts} gusts seen, or "
                   f"{c.sea_watch_s:.0f} s)")  # fmt: skip
        if not why:
            return GO
        hopeless = (sea.gusts >= c.sea_min_gusts
                    and sea.gust_speed_m_s > c.sea_abort_factor * c.sea_survivable_m_s)  # fmt: skip
        if hopeless or held_s >= c.sea_hold_budget_s:
            return Verdict(Decision.ABORT, f"{why} ({_speed(sea)}); held {held_s:.0f} s for "
                                           "it")  # fmt: skip
        return Verdict(Decision.HOLD, why)

    def engaged_sea(self, sea: SeaState) -> Verdict:
        """Whether an approach or engagement may go on: ``BACK_OFF`` once the fixes show gusts,
        or a gust going on, faster than ``sea_survivable_m_s``, before the float runs out of
        stroke."""
        c = self.config
        fast = max(sea.gust_speed_m_s, sea.current_m_s)
        if fast > c.sea_survivable_m_s:
            return Verdict(Decision.BACK_OFF,
                           f"sea state: {_speed(sea)}, faster than the "
                           f"{1e3 * c.sea_survivable_m_s:.0f} mm/s an engagement "
                           "survives")  # fmt: skip
        return GO


def _speed(sea: SeaState) -> str:
    """The sea state in a reason: its gusts' speed and how many were seen."""
    now = f", one going on at {1e3 * sea.current_m_s:.0f} mm/s" if sea.current_m_s else ""
    return (f"gusts of {1e3 * sea.gust_speed_m_s:.0f} mm/s ({sea.gusts} seen in "
            f"{sea.observed_s:.0f} s{now})")  # fmt: skip


class EngagementMonitor:
    """Watches the tool's sensors while it is engaged, against what the plan expects.

    Args:
        config: The rules.
        tare: A reading taken at rest in free water, just before: its wrench is the sensor's
            bias (and the tool's weight), taken off every later reading.
    """

    def __init__(self, config: SupervisorConfig, tare: ToolReading) -> None:
        self.config = config
        self._bias = np.asarray(tare.wrench, dtype=float).copy()
        self._compression: collections.deque[tuple[float, float]] = collections.deque()
        self.closing_m_s = 0.0
        """How fast the float is being compressed at the last reading, m/s (>= 0): the
        steepest rise to it from any reading of the last ``rate_window_s`` at least
        ``CLOSING_MIN_SPAN_S`` before it. Unlike the window's mean rate (the rules'), it is
        not diluted by the readings before a touch: what a retreat must outrun."""

    def load(self, reading: ToolReading) -> np.ndarray:
        """The wrench the site puts on the tool, bias removed, shape (6,)."""
        return np.asarray(reading.wrench, dtype=float) - self._bias

    def update(self, reading: ToolReading, expected_compression_m: float) -> Verdict:
        """Check one reading.

        Args:
            reading: The tool's sensors now.
            expected_compression_m: How far the plan has pushed the tool past where it should
                first meet a stop (its press), metres, >= 0: the float takes that up.

        Returns:
            ``GO``, or ``BACK_OFF`` with the reason.
        """
        c = self.config
        w = self.load(reading)
        force = float(np.linalg.norm(w[:3]))
        if force > c.force_limit_n:
            return Verdict(Decision.BACK_OFF, f"load {force:.0f} N")
        lateral = float(np.hypot(w[0], w[1]))
        if lateral > c.lateral_force_limit_n:
            return Verdict(Decision.BACK_OFF, f"lateral load {lateral:.0f} N")
        s = np.asarray(reading.stroke_m, dtype=float)
        across = float(np.hypot(s[0], s[1]))
        if across > c.lateral_stroke_limit_m:
            return Verdict(Decision.BACK_OFF, f"float pushed {1e3 * across:.0f} mm across")
        compression = -float(s[2])
        ahead = compression + self._compression_rate(reading.time_s, compression) * c.stop_time_s
        if ahead > c.compression_limit_m:
            why = (f"float compressed {1e3 * compression:.0f} mm, {1e3 * ahead:.0f} mm in "
                   f"{c.stop_time_s:.2f} s at this rate")  # fmt: skip
            return Verdict(Decision.BACK_OFF, why)
        taken_up = compression - max(expected_compression_m, 0.0)
        if taken_up > c.stall_stroke_m:
            return Verdict(Decision.BACK_OFF,
                           f"nose stopped: float took up {1e3 * taken_up:.0f} mm more than "
                           "planned")  # fmt: skip
        return GO

    def _compression_rate(self, t_s: float, compression_m: float) -> float:
        """The compression's rate (m/s, >= 0) over the last ``rate_window_s`` of readings."""
        hist = self._compression
        hist.append((t_s, compression_m))
        while len(hist) > 2 and hist[1][0] <= t_s - self.config.rate_window_s:
            hist.popleft()
        t0, c0 = hist[0]
        if t_s - t0 <= 0 or t_s - t0 > 2 * self.config.rate_window_s:
            self.closing_m_s = 0.0
            return 0.0  # no reading in the window before this one (a new segment after a pause)
        self.closing_m_s = max(
            [0.0] + [(compression_m - ci) / (t_s - ti) for ti, ci in hist
                     if t_s - ti >= CLOSING_MIN_SPAN_S]
        )  # fmt: skip
        return max(0.0, (compression_m - c0) / (t_s - t0))

    def seated(self, reading: ToolReading, press_m: float) -> Verdict:
        """Check the last reading of a line that pressed ``press_m`` (m, > 0) past its pose:
        the float must be compressed, or the nose never reached the seat."""
        compression = -float(np.asarray(reading.stroke_m, dtype=float)[2])
        if compression < self.config.seated_min_compression_m:
            return Verdict(Decision.BACK_OFF,
                           f"not seated: the float reads {1e3 * compression:.1f} mm where the "
                           f"plan pressed {1e3 * press_m:.0f} mm past the seat")  # fmt: skip
        return GO

    def free_water(self, reading: ToolReading) -> Verdict:
        """Check a reading where the tool should touch nothing (holding before an entry); the
        compression's rate is kept (``closing_m_s``), for the retreat."""
        c = self.config
        load = float(np.linalg.norm(self.load(reading)[:3]))
        stroke = float(np.linalg.norm(reading.stroke_m))
        compression = -float(np.asarray(reading.stroke_m, dtype=float)[2])
        self._compression_rate(reading.time_s, compression)
        if load > c.free_water_load_n or stroke > c.free_water_stroke_m:
            why = f"touched in free water ({load:.0f} N, float {1e3 * stroke:.0f} mm)"
            return Verdict(Decision.BACK_OFF, why)
        return GO

    def fix(self, innovation_m: float, turned_away: bool = False) -> Verdict:
        """Check an engaged fix: ``innovation_m`` is how far it moved the working point, or,
        ``turned_away`` by the innovation gate, would have moved it (a surge faster than the
        gate widens: the estimate is falling behind the base)."""
        if innovation_m > self.config.fix_jump_m:
            why = f"fix jumped {1e3 * innovation_m:.0f} mm"
            return Verdict(Decision.BACK_OFF, why + (" (turned away by the gate)" * turned_away))
        return GO


class SeatCheck:
    """Whether the cameras put a tool held on its stop where the CAD has the stop.

    The seat holds the nose against the panel itself, whatever the vehicle does: the nose as
    the cameras place it (a fix, the encoders at its capture, the camera-to-flange calibration
    and the float's stroke) must then be on the stop. Each fix already agrees with the motion
    and its own residuals, so a knocked camera mount shows only here.

    Args:
        config: The rules (``seat_*``).
        interface: The interface's name.
        stop_depth_m: How far behind the mouth the stop holds the nose (the CAD's), metres.
    """

    def __init__(self, config: SupervisorConfig, interface: str, stop_depth_m: float) -> None:
        self.config = config
        self.interface = interface
        self.stop_depth_m = stop_depth_m
        self._noses: list[np.ndarray] = []
        self.axial_m = math.nan
        """How far from the stop along the axis at least half the fixes put the nose, metres
        (NaN before ``seat_min_fixes`` fixes): one wild fix is not a knocked mount."""
        self.lateral_m = math.nan
        """... and how far from the axis, metres."""
        self.beyond_m = math.nan
        """The fixes' median depth of the nose past the stop, metres (< 0: short of it)."""
        self.doubt = ""
        """Why the calibration is doubted, once the seat has disagreed; empty until then."""

    def add(self, p_iface_nose: np.ndarray) -> Verdict:
        """Take in one fix's placing of the nose held on its stop.

        Args:
            p_iface_nose: The nose, as the fix places it, shape (3,), metres, in the
                interface frame (mouth centre, z out of the panel).

        Returns:
            ``GO``; with a reason (to log), the first time the seat disagrees.
        """
        c = self.config
        self._noses.append(np.asarray(p_iface_nose, dtype=float).reshape(3))
        if len(self._noses) < c.seat_min_fixes:
            return GO
        p = np.stack(self._noses)
        k = (len(p) - 1) // 2  # at least half the fixes put it this far or further
        self.axial_m = float(np.sort(np.abs(p[:, 2] + self.stop_depth_m))[k])
        self.beyond_m = -float(np.median(p[:, 2] + self.stop_depth_m))
        self.lateral_m = float(np.sort(np.hypot(p[:, 0], p[:, 1]))[k])
        if self.doubt or (self.axial_m <= c.seat_axial_m and self.lateral_m <= c.seat_lateral_m):
            return GO
        where = "past" if self.beyond_m > 0 else "short of"
        self.doubt = (
            f"the cameras put the tool seated in {self.interface} "
            f"{1e3 * self.axial_m:.1f} mm {where} its stop along the axis and "
            f"{1e3 * self.lateral_m:.1f} mm across (at most {1e3 * c.seat_axial_m:.1f} and "
            f"{1e3 * c.seat_lateral_m:.1f}, over {len(self._noses)} fixes): the camera mount "
            "no longer fits its calibration"
        )
        return Verdict(Decision.GO, self.doubt)

    def to_json(self) -> dict:
        """JSON-ready: the interface, the fixes judged, the distances judged and the median
        depth past the stop (mm; None before enough fixes), and whether it disagreed."""

        def mm(v: float) -> float | None:
            return None if math.isnan(v) else 1e3 * v

        return {"interface": self.interface, "fixes": len(self._noses),
                "axial_mm": mm(self.axial_m), "lateral_mm": mm(self.lateral_m),
                "past_stop_mm": mm(self.beyond_m),
                "fits": not self.doubt}  # fmt: skip
