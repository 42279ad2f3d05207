"""The base estimate's front end: localise, track, gate, update and extrapolate.

``FixSource`` turns the wrist cameras' images into base estimates for the executor: a stereo
localisation at rest, a tracked fix (falling back to stereo) on the fly, each checked for
usable images and passed through an innovation gate, then logged. It also keeps what the
supervisor's rules read from that log: the time and uncertainty of the last fix and the working
point's drift velocity. Like the executor, it talks to the arm only through ``RobotInterface``
and imports nothing from the simulator.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from ta40_task.control.sea_state import SeaState, sea_state
from ta40_task.control.supervisor import SupervisorConfig, drift_velocity
from ta40_task.robot_interface import RobotInterface
from ta40_task.vision.image_health import image_health
from ta40_task.vision.localise import Localisation, Localiser
from ta40_task.vision.occlusion import ViewChangeConfig, interface_change
from ta40_task.vision.track import PanelTracker

DIM_RATIO = 0.7
"""A camera's frame darker than this share of its last one is reported: half the lamps failing
leave 50 to 60 % of the level; from one fix to the next, approaching, turning and retreating
(gusts included), a frame keeps 90 % or more."""
DIM_WITHIN_S = 1.5
"""... if that last one is at most this old (farther apart, the view may have changed)."""


class FixKind(enum.Enum):
    """How a fix was made, which sets the processing time the executor allows it."""

    SURVEY = "survey"
    """A stereo pair localised with no estimate to start from: the whole map searched (the
    survey, and weak survey views fused)."""
    STEREO = "stereo"
    """A stereo pair localised around the current estimate (at rest or on the fly)."""
    TRACKED = "tracked"
    """The left image alone, its points followed from the last fix."""


@dataclasses.dataclass(frozen=True)
class FixConfig:
    """Settings of the base estimate's front end (``FixSource``).

    The latencies are the processing budgets of the three kinds of fix (``budgets_s``): the
    simulated time from a capture to its estimate. The simulation does not run while the
    controller computes, so this is where that time goes: at rest the arm waits; on the fly it
    goes on along the old path meanwhile, and the estimate, of the base at the capture, arrives
    late. Each budget is set above the p99 of its kind on one idle process of the reference
    machine (``ta40 bench episode``); a fix that overran its budget is flagged in campaigns.

    Attributes:
        localisation_latency_s: A stereo fix around the current estimate (at rest or on the
            fly).
        survey_latency_s: A survey fix, made with no estimate to start from (the whole map
            searched; the arm waits at rest).
        track_latency_s: An on-the-fly fix made by the tracker (one image, no feature search).
            A refresh of the tracker's points (``track_min_points``) runs after the estimate,
            within the track period before the next capture.
        track_min_points: A track that leaves the tracker fewer points than this is followed by
            a feature search of the same image around the tracked pose, which gives it new ones
            (the view closes in as the tool nears the interface, and points leave it).
        full_update_max_deg: An on-the-fly fix whose base rotation is known to this (1 sigma)
            replaces the estimate; a less certain one only moves the working point.
        gate_m: A re-localisation further than this from the current estimate is rejected (the
            base cannot have moved that far; close to the panel, few features can give a
            confident but wrong pose).
        gate_deg: Likewise for rotation.
        gate_growth_m_s: The gate widens by this for every second since the last accepted
            estimate (the base keeps drifting meanwhile).
        drift_lead_s: On-the-fly fixes are extrapolated along the base's drift (its velocity
            from the last two fixes at the working point) to this long after they take effect:
            about a blend plus half a fix period, the middle of the time the estimate is used.
            0 turns the extrapolation off.
        drift_window_s: Two fixes further apart than this give no drift velocity.
        drift_max_m_s: Drift velocities above this are taken as this (a bad pair of fixes must
            not throw the arm).
    """

    localisation_latency_s: float = 0.45
    survey_latency_s: float = 0.4
    track_latency_s: float = 0.08
    track_min_points: int = 100
    full_update_max_deg: float = 0.1
    gate_m: float = 0.010
    gate_deg: float = 0.5
    gate_growth_m_s: float = 0.020
    drift_lead_s: float = 0.5
    drift_window_s: float = 1.5
    drift_max_m_s: float = 0.05

    @property
    def budgets_s(self) -> dict[FixKind, float]:
        """The processing time each kind of fix is allowed (simulated time from its capture
        to its use), seconds."""
        return {FixKind.SURVEY: self.survey_latency_s, FixKind.STEREO: self.localisation_latency_s,
                FixKind.TRACKED: self.track_latency_s}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class FixRecord:
    """One accepted fix.

    Attributes:
        time_s: When its images were taken, s.
        T_panel_base: The estimate, (4, 4), metres.
        kind: How it was made.
        processing_ms: Wall time from its images to its estimate: what its latency budget
            (``ExecutorConfig``) stands for.
        refresh_ms: Wall time spent after the estimate giving the tracker new points from the
            same image (a feature search), which must be done before the next tracked capture;
            0 when none was needed.
    """

    time_s: float
    T_panel_base: np.ndarray
    kind: FixKind
    processing_ms: float
    refresh_ms: float = 0.0

    @property
    def tracked(self) -> bool:
        """Whether the tracker made it."""
        return self.kind is FixKind.TRACKED


class FixSource:
    """Base estimates from the wrist cameras, with the log of every fix accepted.

    The counters and the fix log are cleared by ``new_run``; the image-health memory, the
    gate's last-fix time, the last sigma and the last update (for the drift extrapolation)
    carry over from one run to the next.

    Args:
        robot: The arm (encoders, images, time).
        localiser: The base localiser (calibrated rig, panel map).
        config: Its settings (gate, latencies, tracking, drift).
        tracker: Follows the panel between full localisations on the fly (left camera only);
            None makes every fix a full localisation.
        on_image_fault: Called with what is wrong (e.g. ``"left camera black"``) when the
            cameras' frames turn bad, once until that changes.
        interfaces: The panel's interfaces from its CAD: name to ``(T_panel_iface (4, 4),
            outer radius m)``; the one nearest the working point is watched for occlusions
            (``ta40_task.vision.occlusion``) from one fix to the next.
        view_change: The occlusion check's thresholds.

    Attributes:
        relocs: Accepted localisations this run (tracked ones included).
        reloc_fails: Failed attempts this run: fixes the gate turned away, unusable images
            and failed stereo localisations.
        tracked: Accepted fixes this run that came from the tracker.
        log: Every accepted fix this run.
        motion: ``(capture time s, T_panel_base (4, 4))`` of every good localisation this run,
            the ones the gate turned away too: what the sea state is read from.
        last_fix_s: Time of the last accepted fix, s (the gate widens from it).
        last_sigma_m: The last accepted fix's 1-sigma position uncertainty at the check point
            (or of the base, without one), m; None before any.
        last_update: ``(capture time s, T_panel_base (4, 4))`` of the last on-the-fly update,
            the start of the next drift velocity; None before any.
        last_pair: ``(left, right, q)`` of the last usable stereo capture, for
            ``localise_views``.
        last_attempt: The last stereo localisation computed (accepted or not; None before any).
        view_occluded: The last check found the working interface's view occluded (None
            before any check, and after a check that could not tell).
        turned_away_m: How far the last fix, a good one that the gate turned away, put the
            working point (or the base, without one) from the estimate, m; None when the last
            fix tried was accepted or failed on its own. Engaged, such a fix is a jump the
            supervisor must hear of: the base surged faster than the gate widens.
        doubt_m: How far the estimate may be off: the largest such turned-away innovation
            since the last accepted fix, m (0 after one).
        watch_views: Whether fixes check the working interface's view (the executor watches
            the way in, not the tool in the interface, which changes the view itself).
    """

    def __init__(
        self,
        robot: RobotInterface,
        localiser: Localiser,
        config: FixConfig,
        tracker: PanelTracker | None,
        on_image_fault: Callable[[str], None],
        interfaces: dict[str, tuple[np.ndarray, float]] | None = None,
        view_change: ViewChangeConfig | None = None,
    ) -> None:
        self.robot = robot
        self.localiser = localiser
        self.config = config
        self.tracker = tracker
        self.on_image_fault = on_image_fault
        self.relocs = 0
        self.reloc_fails = 0
        self.tracked = 0
        self.log: list[FixRecord] = []
        self.motion: list[tuple[float, np.ndarray]] = []
        self.last_fix_s = 0.0
        self.last_sigma_m: float | None = None
        self.last_update: tuple[float, np.ndarray] | None = None
        self._last_images: dict[str, np.ndarray] = {}
        self._last_levels: dict[str, tuple[float, float]] = {}  # camera: (time s, level DN)
        self._last_image_q: np.ndarray | None = None
        self._image_fault = ""
        self.last_pair: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.last_attempt: Localisation | None = None
        self.interfaces = dict(interfaces or {})
        self.view_change = view_change or ViewChangeConfig()
        self.view_occluded: bool | None = None
        self.turned_away_m: float | None = None
        self.doubt_m = 0.0
        self.watch_views = True
        self._last_view: tuple[float, np.ndarray, np.ndarray, str] | None = None

    def new_run(self) -> None:
        """Clear the counters, the fix log and the motion log for a new program run."""
        self.relocs = self.reloc_fails = self.tracked = 0
        self.log = []
        self.motion = []

    # --- fixes ----------------------------------------------------------------------------

    def localise(
        self, current: np.ndarray | None = None, p_work: np.ndarray | None = None
    ) -> Localisation | None:
        """Capture a stereo pair and localise; the tracker follows the panel from this fix.

        Args:
            current: The current estimate ``T_panel_base``, (4, 4); with it, only a fix
                consistent with it is accepted (``accept``).
            p_work: The working point, (3,), panel frame, m: the gate is on where the two
                estimates put it (else on the base pose).

        Returns:
            The accepted localisation, or None (counted as a failure).
        """
        self.turned_away_m = None
        pair = self.robot.capture_stereo()
        q = self.robot.read_joints()
        if not self.images_usable(q, pair.left, pair.right):
            self.reloc_fails += 1
            return None
        self.last_pair = (pair.left, pair.right, q)
        res = self.last_attempt = self.localiser.localise(
            pair.left, pair.right, q, p_check_panel=p_work, prior_T_panel_base=current
        )
        if not self.accept(res, current, p_work):
            return None
        ms = res.timings_ms["total"] + self._watch_view(pair.left, res, p_work)
        self.record(res, FixKind.SURVEY if current is None else FixKind.STEREO, ms)
        if self.tracker is not None:
            self.tracker.start(pair.left, res.track)
        return res

    def _watch_view(self, left: np.ndarray, res: Localisation, p_work: np.ndarray | None) -> float:
        """Compare what the left camera sees of the working interface with the last fix's
        view, the camera's motion taken out; report an occlusion when it starts and ends.
        Returns the time it took, ms (part of the fix's processing)."""
        if p_work is None or not self.interfaces or not self.watch_views:
            self._last_view = None
            return 0.0
        t0 = time.perf_counter()
        name = min(self.interfaces, key=lambda n: float(
            np.linalg.norm(self.interfaces[n][0][:3, 3] - np.asarray(p_work))))  # fmt: skip
        T_panel_iface, radius = self.interfaces[name]
        T_left_iface = res.panel.T_left_panel @ T_panel_iface
        now = self.robot.time_s
        last, self._last_view = self._last_view, (now, left, T_left_iface, name)
        share = None
        if last is not None and last[3] == name and now - last[0] <= self.view_change.max_gap_s:
            share = interface_change(last[1], left, self.localiser.calib.left.K, last[2],
                                     T_left_iface, radius, self.view_change)  # fmt: skip
        occluded = None if share is None else share > self.view_change.occluded_share
        if occluded and not self.view_occluded:
            self.on_image_fault(f"left camera: {share:.0%} of {name}'s view changed since the "
                                "last fix beyond the camera's motion (occlusion?)")  # fmt: skip
        elif occluded is False and self.view_occluded:
            self.on_image_fault(f"left camera: {name}'s view clear again")
        self.view_occluded = occluded if occluded is not None else None
        return 1e3 * (time.perf_counter() - t0)

    def localise_views(
        self, views: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
    ) -> Localisation | None:
        """Several weak survey views fused (``Localiser.localise_views``); counted, recorded and
        followed by the tracker like ``localise``.

        Args:
            views: ``(left, right, q)`` of each view, oldest first (``last_pair`` of each).

        Returns:
            The accepted localisation, or None (counted as a failure).
        """
        res = self.last_attempt = self.localiser.localise_views(views)
        if not self.accept(res, None, None):
            return None
        self.record(res, FixKind.SURVEY, res.timings_ms["total"])
        if self.tracker is not None:
            self.tracker.start(views[-1][0], res.track)
        return res

    def on_the_fly(
        self, current: np.ndarray, p_work: np.ndarray
    ) -> tuple[Localisation | None, float, bool]:
        """A fix while moving: ``(fix or None, its latency s, whether a good estimate was only
        turned away by the gate)``.

        Tracked while the tracker follows points, else (or if the track fails) a stereo
        localisation, which restarts the tracker. When a track leaves fewer than
        ``track_min_points``, the same image's features are matched around the tracked pose to
        give the tracker new ones. (Localising from the left image alone was tried: close to
        the panel it was 2.4 mm off at the 95th percentile, against 0.7 mm for a track or a
        stereo fix.) A good track that the gate turns away is not followed by a stereo fix:
        that would be turned away too (the estimate has fallen behind a fast drift, and the
        gate widens with time); the tracker keeps its points.

        Args:
            current: The current estimate ``T_panel_base``, (4, 4).
            p_work: The working point, (3,), panel frame, m (the gate's check point).
        """
        cfg = self.config
        tr = self.tracker
        self.turned_away_m = None
        if tr is not None and tr.active:
            frame = self.robot.capture_left()
            q = self.robot.read_joints()
            if not self.images_usable(q, frame.image):
                self.reloc_fails += 1
                return None, 0.0, False
            res = tr.track(frame.image, q, current, p_work)
            if res.ok:
                if not self.accept(res, current, p_work):
                    return None, cfg.track_latency_s, True
                ms = res.timings_ms["total"] + self._watch_view(frame.image, res, p_work)
                refresh_ms = 0.0
                if tr.n_points < cfg.track_min_points:
                    # After the estimate is out: the next capture, a track period on, needs it.
                    t0 = time.perf_counter()
                    fresh = self.localiser.left_matches(frame.image, res.panel.T_left_panel)
                    if len(fresh) > tr.n_points:
                        tr.start(frame.image, fresh)
                    refresh_ms = 1e3 * (time.perf_counter() - t0)
                self.record(res, FixKind.TRACKED, ms, refresh_ms)
                return res, cfg.track_latency_s, False
        return self.localise(current, p_work), cfg.localisation_latency_s, False

    @property
    def capture_q(self) -> np.ndarray | None:
        """The encoders at the last capture, (6,) rad (None before one): what that capture's
        fix was computed with."""
        return None if self._last_image_q is None else self._last_image_q.copy()

    def images_usable(
        self, q: np.ndarray, left: np.ndarray, right: np.ndarray | None = None
    ) -> bool:
        """Whether the cameras' frames can be localised from: not black, and not a repeat of
        the last frame while the arm has moved since (a frozen camera). A bad frame is reported
        (``on_image_fault``) with what is wrong, once until it changes; so is a frame much
        darker than the camera's last one (lamps failing), though it is still used.

        Args:
            q: The joints at the capture, (6,), rad.
            left: The left camera's image.
            right: The right camera's image, or None for a left-only capture.
        """
        moved = self._last_image_q is not None and np.abs(q - self._last_image_q).max() > 1e-3
        now = self.robot.time_s
        bad, notes = [], []
        for name, img in (("left", left), ("right", right)):
            if img is None:
                continue
            health = image_health(img, self._last_images.get(name) if moved else None)
            self._last_images[name] = img
            t_last, level_last = self._last_levels.get(name, (-math.inf, math.nan))
            if health.black:
                bad.append(f"{name} camera black")
                continue
            self._last_levels[name] = (now, health.mean_level)
            if health.frozen:
                bad.append(f"{name} camera frozen")
            elif now - t_last <= DIM_WITHIN_S and health.mean_level < DIM_RATIO * level_last:
                notes.append(f"{name} camera {1.0 - health.mean_level / level_last:.0%} darker "
                             f"than {now - t_last:.1f} s before (lamps?)")  # fmt: skip
        self._last_image_q = np.array(q, dtype=float)
        why = ", ".join(bad + notes)
        if why and why != self._image_fault:
            self.on_image_fault(why)
        self._image_fault = why
        return not bad

    def accept(
        self,
        res: Localisation,
        current: np.ndarray | None,
        p_work: np.ndarray | None,
    ) -> bool:
        """Whether a localisation is usable (a failure is counted). With ``current`` (4, 4),
        only one consistent with it is: an innovation gate that widens with the time since the
        last accepted fix, on the base pose, or with ``p_work`` (3,), panel frame, on where the
        two put that working point in the base frame."""
        ok = res.ok
        self.turned_away_m = None
        if ok:
            self.motion.append((self.robot.time_s, res.T_panel_base))
        if ok and current is not None:
            d = np.linalg.inv(current) @ res.T_panel_base
            age = self.robot.time_s - self.last_fix_s
            gate = self.config.gate_m + self.config.gate_growth_m_s * age
            if p_work is None:
                angle = math.degrees(Rotation.from_matrix(d[:3, :3]).magnitude())
                rot_gate = self.config.gate_deg * gate / self.config.gate_m
                off = float(np.linalg.norm(d[:3, 3]))
                ok = off <= gate and angle <= rot_gate
            else:
                b_cur = np.linalg.inv(current) @ np.append(p_work, 1.0)
                b_new = np.linalg.inv(res.T_panel_base) @ np.append(p_work, 1.0)
                off = float(np.linalg.norm(b_cur[:3] - b_new[:3]))
                ok = off <= gate
            if not ok:
                self.turned_away_m = off
                self.doubt_m = max(self.doubt_m, off)
        if ok:
            self.doubt_m = 0.0
        if not ok:
            self.reloc_fails += 1
        return ok

    def record(
        self, res: Localisation, kind: FixKind, processing_ms: float, refresh_ms: float = 0.0
    ) -> None:
        """Count an accepted fix and keep it with its processing times (``FixRecord``, ms)."""
        self.relocs += 1
        self.tracked += kind is FixKind.TRACKED
        self.last_fix_s = self.robot.time_s
        self.log.append(FixRecord(self.robot.time_s, res.T_panel_base, kind,
                                  float(processing_ms), float(refresh_ms)))  # fmt: skip
        sigma = res.sigma_check_m
        self.last_sigma_m = float(sigma) if math.isfinite(sigma) else res.sigma_base_pos_m

    # --- the estimate ---------------------------------------------------------------------

    def updated(self, T_prior: np.ndarray, fix: Localisation, p_work: np.ndarray) -> np.ndarray:
        """The estimate ``T_panel_base`` (4, 4) after an on-the-fly fix: the fix itself when
        its rotation is well determined, else only its placing of the working point ``p_work``
        (3,), panel frame (close to the panel the cameras may see too small a patch to fix the
        rotation)."""
        rot_cov = fix.covariance_base[:3, :3]
        sigma_rot = math.degrees(math.sqrt(max(np.linalg.eigvalsh(rot_cov).max(), 0.0)))
        if sigma_rot <= self.config.full_update_max_deg:
            return fix.T_panel_base
        return at_working_point(T_prior, fix.T_panel_base, p_work)

    def extrapolated(
        self,
        T_new: np.ndarray,
        t_capture: float,
        p_work: np.ndarray,
        z_base_held: np.ndarray | None = None,
    ) -> np.ndarray:
        """An updated estimate (4, 4), captured at ``t_capture`` (s), moved along the base's
        drift to ``drift_lead_s`` after now: the velocity is that of the working point
        ``p_work`` (3,), panel frame, as seen from the base, between the previous update
        (``last_update``) and this one, which becomes the previous.

        ``z_base_held`` (3,), a unit axis in the base frame: the move's component along it is
        dropped when positive (a move the other way, or across, is kept). The executor holds the
        interface's inward axis from the watched approach on: there the float, read every control
        step, follows the vehicle along the axis better than fixes 0.6 s apart; a drift carried
        on past a gust's turn drove a seated stab into its stop.
        """
        cfg = self.config
        prev, self.last_update = self.last_update, (t_capture, T_new)
        if prev is None or cfg.drift_lead_s <= 0:
            return T_new
        dt = t_capture - prev[0]
        if not 0.0 < dt <= cfg.drift_window_s:
            return T_new
        p = np.append(p_work, 1.0)
        v = (np.linalg.inv(T_new) @ p - np.linalg.inv(prev[1]) @ p)[:3] / dt
        speed = float(np.linalg.norm(v))
        if speed > cfg.drift_max_m_s:
            v *= cfg.drift_max_m_s / speed
        move_base = v * (self.robot.time_s - t_capture + cfg.drift_lead_s)
        if z_base_held is not None:
            along = float(move_base @ z_base_held)
            if along > 0.0:
                move_base = move_base - along * z_base_held
        shift = np.eye(4)
        shift[:3, 3] = -move_base
        return T_new @ shift

    def sea_state(self, p_work: np.ndarray, config: SupervisorConfig) -> SeaState:
        """The sea state (``control.sea_state``, with ``config``'s ``sea_*`` settings) at the
        working point ``p_work`` (3,), panel frame, m, from this run's good localisations
        (``motion``)."""
        if not self.motion:
            return SeaState.unobserved()
        t = np.array([m[0] for m in self.motion])
        T_base_panel = np.linalg.inv(np.stack([m[1] for m in self.motion]))
        p = T_base_panel[:, :3, :3] @ p_work + T_base_panel[:, :3, 3]
        c = config
        return sea_state(t, p, self.robot.time_s, c.sea_memory_s, c.sea_calm_m_s,
                         c.sea_max_gap_s, c.sea_separation_s, c.sea_min_gusts)  # fmt: skip

    def drift_at(
        self, p_work: np.ndarray, window_s: float, min_fixes: int
    ) -> np.ndarray | None:
        """The working point's drift velocity (3,), m/s, base frame, from this run's fixes
        (``drift_velocity`` over the last ``window_s`` seconds, from at least ``min_fixes``
        fixes); None without a fix."""
        if not self.log:
            return None
        t = np.array([f.time_s for f in self.log])
        T_base_panel = np.linalg.inv(np.stack([f.T_panel_base for f in self.log]))
        p = T_base_panel[:, :3, :3] @ p_work + T_base_panel[:, :3, 3]
        return drift_velocity(t, p, self.robot.time_s, window_s, min_fixes)


def at_working_point(T_prior: np.ndarray, T_fix: np.ndarray, p_panel: np.ndarray) -> np.ndarray:
    """The prior base estimate (4, 4) moved so that the working point ``p_panel`` (3,), panel
    frame, sits where a fix ``T_fix`` (4, 4) puts it in the base frame (the prior's rotation
    is kept)."""
    p_base = np.linalg.inv(T_fix)[:3, :3] @ p_panel + np.linalg.inv(T_fix)[:3, 3]
    T = T_prior.copy()
    T[:3, 3] = p_panel - T_prior[:3, :3] @ p_base
    return T
