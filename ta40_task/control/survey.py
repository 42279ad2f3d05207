"""The survey: the base found from planned views before a program starts.

The views come from ``tasks.survey_plan`` (searched over distance, aim, roll and tilt, scored by
reach, clear paths and the map features each is predicted to see), in ``SurveyOrder``: after a
view that gives no estimate, the next is one as near or nearer, or the next by score. Each view
is reached by a checked Ruckig move (a blocked path skips the view, logged); the arm settles,
one stereo pair is localised with no estimate to start from, and the arm waits while it is
processed. Once two views have given no estimate, the weak views are fused in one refinement
(``FixSource.localise_views``) after each further failure.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ta40_task.control.execution import Failure, LoopContext, hold
from ta40_task.control.supervisor import Decision, Phase, Verdict
from ta40_task.motion.joint import plan_joint_move
from ta40_task.tasks.survey_plan import SurveyOrder, Viewpoint
from ta40_task.vision.localise import Localisation


@dataclasses.dataclass(frozen=True)
class SurveyOutcome:
    """What a survey found.

    Attributes:
        fix: The accepted localisation, or None if no view gave one.
        q: The joints the arm is at, (6,), rad.
        view: The view whose images gave the estimate (the last of the fused ones), or None.
        views_localised: Survey views localised from.
        fused: The estimate came from weak views fused.
        attempts: Every localisation of one stereo pair computed on the way, in order
            (accepted or not; a view whose images were unusable gives none).
        failure: A move on the way that did not follow (the arm stopped in free water), or None.
    """

    fix: Localisation | None
    q: np.ndarray
    view: Viewpoint | None = None
    views_localised: int = 0
    fused: bool = False
    attempts: tuple[Localisation, ...] = ()
    failure: Failure | None = None

    @property
    def T_panel_base(self) -> np.ndarray | None:
        """The base estimate, (4, 4), metres; None without a fix."""
        return None if self.fix is None else self.fix.T_panel_base


def survey(
    ctx: LoopContext, q: np.ndarray, order: SurveyOrder, T_panel_dock: np.ndarray
) -> SurveyOutcome:
    """Localise from the views of ``order``, starting from the joints ``q`` (6,) rad, the
    paths checked at the nominal dock ``T_panel_dock`` (4, 4)."""
    cfg, fs, sup, robot = ctx.config, ctx.fix_source, ctx.supervisor, ctx.robot
    weak: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # views that gave no fix
    attempts: list[Localisation] = []

    def outcome(fix: Localisation | None, view: Viewpoint | None = None, fused: bool = False,
                failure: Failure | None = None) -> SurveyOutcome:  # fmt: skip
        return SurveyOutcome(fix, q, view, order.localised_from, fused, tuple(attempts), failure)

    while (view := order.next()) is not None:
        move = plan_joint_move(q, view.q, ctx.model, cfg.control_dt_s, speed_scale=0.5)
        hit = ctx.first_hit(move.trajectory.q, T_panel_dock, False) if move.ok else None
        if not move.ok or hit is not None:
            why = f"survey view {view.describe()}: path {hit or move.status.value}; skipped"
            sup.note(robot.time_s, Phase.SURVEY, Verdict(Decision.HOLD, why))
            continue
        verdict = ctx.stream(move.trajectory, None).verdict  # planned, checked
        if verdict.decision is not Decision.GO:
            sup.note(robot.time_s, Phase.TRANSIT, verdict)
            return outcome(None, failure=Failure.stopped(0, verdict.reason, T_panel_dock))
        q = view.q
        hold(robot, q, cfg.settle_s)
        fs.last_pair = fs.last_attempt = None
        fix = fs.localise()
        if fs.last_attempt is not None:
            attempts.append(fs.last_attempt)
        hold(robot, q, cfg.fixes.survey_latency_s)  # processing the pair
        nearer = order.localised(view, fix is not None)
        if fix is not None:
            return outcome(fix, view)
        if fs.last_pair is not None:
            weak.append(fs.last_pair)
        then = "views as near or nearer next" if nearer else "the next view by score"
        why = f"survey view {view.describe()} gave no estimate; {then}"
        sup.note(robot.time_s, Phase.SURVEY, Verdict(Decision.HOLD, why))
        if len(weak) >= 2:
            fused = fs.localise_views(weak)
            hold(robot, q, cfg.fixes.survey_latency_s * len(weak))  # processing them all
            if fused is not None:
                why = f"{len(weak)} weak survey views fused: the base from the last"
                sup.note(robot.time_s, Phase.SURVEY, Verdict(Decision.GO, why))
                return outcome(fused, view, fused=True)
    if not order.plan.ok:
        sup.note(robot.time_s, Phase.SURVEY, Verdict(Decision.HOLD, order.plan.why_none()))
    return outcome(None)
