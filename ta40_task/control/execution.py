"""The executor's vocabulary: where its base pose comes from (``Mode``), why it stopped
(``Cause``), its settings (``ExecutorConfig``), what it did (``ExecutionResult``), and what the
parts of the loop share (``LoopContext``, ``Attempt``, ``BackOff``, ``Streamed``).

Kept apart from ``ta40_task.control.executor`` so that the parts it delegates to
(``ta40_task.control.entry``, ``ta40_task.control.segment``) share them without importing it; the
executor re-exports the first four.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Callable

import numpy as np

from ta40_task.control.fixes import FixConfig, FixRecord, FixSource
from ta40_task.control.plan_check import Collision
from ta40_task.control.supervisor import (
    EngagementMonitor,
    SeatCheck,
    Supervisor,
    SupervisorConfig,
    Verdict,
)
from ta40_task.kinematics import RobotDescription
from ta40_task.motion.compliance import FloatFollowConfig, FloatFollower
from ta40_task.motion.trajectory import JointTrajectory
from ta40_task.panel.cad import PanelCAD
from ta40_task.robot_interface import RobotInterface
from ta40_task.tasks.survey_plan import SurveySearch


class Mode(enum.Enum):
    """Where the executor's base pose comes from."""

    CLOSED = "closed"
    """Localised by the wrist cameras (the product)."""
    OPEN = "open"
    """The nominal docking pose: the offline program replayed as if docked as planned."""
    ORACLE = "oracle"
    """The simulator's true base pose (diagnostics only)."""


class Cause(enum.Enum):
    """Why an execution stopped early (``NONE``: it ran to the end)."""

    NONE = "none"
    LOCALISATION = "localisation"
    UNREACHABLE = "unreachable"
    LIMITS = "limits"
    COLLISION = "collision"
    TOLERANCE = "tolerance"
    TIMEOUT = "timeout"
    BACK_OFF = "back_off"
    """The supervisor backed off an engagement and had no retries left (arm at the stand-off)."""
    HOLD = "hold"
    """The conditions for entering never came within the hold budget (arm at the stand-off)."""
    JOINT_TRACKING = "joint_tracking"
    """A joint did not follow its command (a lagging servo, a jumping or stuck encoder)."""
    PLAN_COLLISION = "plan_collision"
    """A planned motion would hit the site, as the CAD puts it at the current estimate."""
    CALIBRATION = "calibration"
    """The cameras put a seated tool off its stop: the camera-to-flange calibration no longer
    holds, and no interface was entered again (arm at the stand-off)."""
    SEA_STATE = "sea_state"
    """The fixes showed gusts beyond what an engagement survives, and the sea did not calm
    within the stand-off watch's budget: the arm withdrew, or never went in (arm at the
    stand-off)."""


@dataclasses.dataclass(frozen=True)
class ExecutorConfig:
    """Executor settings.

    Attributes:
        control_dt_s: Control period.
        settle_s: Hold before a capture, so that the arm is still.
        correction_time_s: Shortest blend onto a path corrected by an on-the-fly
            re-localisation (the joint limits may need a longer one).
        survey_search: The survey views searched when the site's square-on view is not
            feasible or gives no estimate (``tasks.survey_plan``).
        survey_attempts: Most survey views localised from before the run aborts. A plain face
            in turbid water may need six (two of three such generated sites that gave up
            after four views localised by their sixth); each costs a few seconds in free water.
        fixes: The base estimate's front end: its gate, latency budgets, tracking and drift
            extrapolation (``FixConfig``).
        supervisor: The supervisor's rules (go, hold, back off, retry, abort).
        follow: How the arm follows the tool's float while engaged.
        hold_period_s: While holding before an entry, the wait between fixes (besides their
            processing).
        sea_watch_period_s: While watching the sea from the stand-off in gusts, the wait between
            fixes (besides their processing): as often as the fixes of a tracked line (0.6 s),
            so that a gust's speed reads the same either way.
        sea_calm_period_s: ... and while no gust has been seen: fixes 0.8 s apart (1.15 s for a
            stereo fix, within ``sea_max_gap_s``) still see one (a 3 s gust's mean speed over
            0.8 s is 0.89 of its peak), for fewer images.
        retreat_speed_m_s: Speed of a back-off along the interface axis.
        retreat_margin: A back-off from a float being compressed (the vehicle closing in)
            leaves at this many times the compression's rate, if that is faster: slower, the
            float runs out of stroke before the arm gets away (a 115 mm/s surge bottomed a
            hot stab backing off at 50 mm/s, at 10 kN).
        retreat_max_speed_m_s: ... up to this.
        retreat_accel_m_s2: A back-off's acceleration along the axis (its line is slowed if
            that breaks a joint limit): a back-off from a surge must be at speed in a fraction
            of the float's stroke.
        retreat_jerk_m_s3: ... and its jerk.
    """

    control_dt_s: float = 1.0 / 60.0
    settle_s: float = 0.5
    correction_time_s: float = 0.3
    survey_search: SurveySearch = dataclasses.field(default_factory=SurveySearch)
    survey_attempts: int = 8
    fixes: FixConfig = dataclasses.field(default_factory=FixConfig)
    supervisor: SupervisorConfig = dataclasses.field(default_factory=SupervisorConfig)
    follow: FloatFollowConfig = dataclasses.field(default_factory=FloatFollowConfig)
    hold_period_s: float = 0.3
    sea_watch_period_s: float = 0.52
    sea_calm_period_s: float = 0.7
    retreat_speed_m_s: float = 0.05
    retreat_margin: float = 1.5
    retreat_max_speed_m_s: float = 0.2
    retreat_accel_m_s2: float = 1.0
    retreat_jerk_m_s3: float = 10.0

    def retreat_speed(self, closing_m_s: float) -> float:
        """The speed of a back-off (m/s) from a float compressed at ``closing_m_s`` (m/s)."""
        fast = min(self.retreat_margin * max(closing_m_s, 0.0), self.retreat_max_speed_m_s)
        return max(self.retreat_speed_m_s, fast)


@dataclasses.dataclass(frozen=True)
class ExecutionResult:
    """What the executor did.

    Attributes:
        completed: Every segment was carried out.
        cause: Why it stopped early, or ``NONE``.
        detail: An explanation.
        T_panel_base: The last base estimate, (4, 4) (NaN if there was none).
        relocalisations: Successful localisations made (tracked ones included).
        localisation_failures: Failed attempts: fixes turned away by the gate, and stereo
            localisations that failed (a failed track is followed by one, and counts only
            through it).
        segments_done: Segments carried out.
        fixes: Every accepted localisation (``FixRecord``: its processing times are the
            localiser's or tracker's own, without the image capture).
        tracked: Accepted on-the-fly fixes that came from the tracker.
        aborted: The supervisor stopped the task on purpose, with the arm backed off to the
            stand-off (or never sent in).
        retries: Engagements tried again after a back-off.
        retry_time_s: Time from each back-off to the retried engagement's start, summed.
        decisions: The supervisor's log: ``{t_s, phase, decision, reason}`` each.
        seat_checks: Each seat the cameras were checked on (``SeatCheck.to_json``).
    """

    completed: bool
    cause: Cause
    detail: str
    T_panel_base: np.ndarray
    relocalisations: int
    localisation_failures: int
    segments_done: int
    fixes: tuple[FixRecord, ...] = ()
    tracked: int = 0
    aborted: bool = False
    retries: int = 0
    retry_time_s: float = 0.0
    decisions: tuple[dict, ...] = ()
    seat_checks: tuple[dict, ...] = ()


@dataclasses.dataclass(frozen=True)
class BackOff:
    """A segment, or the hold before an entry, stopped by the supervisor: the last command
    (positions (6,) rad, and velocities (6,) rad/s, None at rest), the estimate
    ``T_panel_base`` (4, 4), why, and how fast the float was being compressed (m/s: the
    interface closing in on the tool)."""

    q: np.ndarray
    T_panel_base: np.ndarray
    reason: str
    qd: np.ndarray | None = None
    closing_m_s: float = 0.0


@dataclasses.dataclass(frozen=True)
class Failure:
    """A part of the loop that could not be carried out: the executor's cause, why, the
    estimate ``T_panel_base`` (4, 4), and whether it is a deliberate stop with the arm in free
    water (``aborted``). ``hit``: the plan was refused before anything moved, where it first
    hits the site."""

    cause: Cause
    detail: str
    T_panel_base: np.ndarray
    aborted: bool = False
    hit: Collision | None = None

    @classmethod
    def stopped(cls, i: int, reason: str, T_panel_base: np.ndarray) -> Failure:
        """A joint that did not follow its command during segment ``i`` (``reason``): the arm
        stopped in free water, at the estimate ``T_panel_base`` (4, 4)."""
        why = f"segment {i}: {reason}; arm stopped in free water"
        return cls(Cause.JOINT_TRACKING, why, T_panel_base, aborted=True)


@dataclasses.dataclass(frozen=True)
class Streamed:
    """How a streamed move ended: GO (done), or why it stopped; the last command (positions
    (6,) rad) and, if the arm was left moving, its velocities (6,) rad/s."""

    verdict: Verdict
    q: np.ndarray
    qd: np.ndarray | None = None


@dataclasses.dataclass
class Attempt:
    """What one engagement carries from segment to segment: its monitor (with the tare taken
    before it), the float follower's offset, the press its line left, and its seat's check
    (from the first fix on the seat)."""

    monitor: EngagementMonitor
    follower: FloatFollower
    press_m: float = 0.0
    seat: SeatCheck | None = None


@dataclasses.dataclass(frozen=True)
class LoopContext:
    """What the parts of the loop run with (``Executor`` builds it for each).

    Attributes:
        robot: The arm.
        model: The kinematic model the controller knows, with the program's tool.
        cad: The panel CAD.
        config: The executor's settings.
        fix_source: The base estimate's front end.
        supervisor: The run's supervisor (tracking rule, log).
        attempt: The engagement under way.
        first_hit: Where joint samples ``(N, 6)`` first hit the site at an estimate, the tool
            starting in an interface or not; None if clear.
        stream: Streams a planned move, every step checked, the tool watched if a monitor
            is given (``Executor._stream``).
        stop: Brakes the arm from a last command (positions, velocities or None) to rest;
            the joints it ends at.
        measure: The base estimate in a mode, from the current one (ORACLE: the truth).
    """

    robot: RobotInterface
    model: RobotDescription
    cad: PanelCAD
    config: ExecutorConfig
    fix_source: FixSource
    supervisor: Supervisor
    attempt: Attempt
    first_hit: Callable[[np.ndarray, np.ndarray, bool], Collision | None]
    stream: Callable[[JointTrajectory, EngagementMonitor | None], Streamed]
    stop: Callable[[np.ndarray, np.ndarray | None], np.ndarray]
    measure: Callable[[Mode, np.ndarray], np.ndarray | None]


def hold(robot: RobotInterface, q: np.ndarray, seconds: float) -> None:
    """Command the joints ``q`` (6,) rad and let ``seconds`` pass."""
    robot.command_joints(q)
    robot.advance(seconds)
