"""The executor's logic on fakes: the fix source's extrapolation along the drift and its fallbacks,
the interface checks, blends, back-offs and the watched move (its episodes in
``tests/episodes/test_executor_episodes.py``)."""

from __future__ import annotations

import numpy as np
import pytest

from ta40_task.control.fixes import FixConfig
from ta40_task.motion.trajectory import JointTrajectory


def test_fixes_are_extrapolated_along_the_drift():
    """A base drifting at constant velocity: the second fix, carried forward, lands on where the
    base will be ``drift_lead_s`` after now; a fast pair is capped, an old pair is not used."""
    import types

    from ta40_task.control.fixes import FixSource

    def T_at(t, v):  # the panel seen from a base that moves at v (panel frame), m/s
        T = np.eye(4)
        T[:3, 3] = np.array([1.0, 0.2, -0.3]) + v * t
        return T

    p_work = np.array([0.1, -0.2, 0.05])
    v = np.array([0.01, -0.004, 0.002])
    robot = types.SimpleNamespace(time_s=2.9)
    fs = FixSource(robot, None, FixConfig(), None, on_image_fault=lambda why: None)
    assert fs.last_update is None
    assert np.array_equal(fs.extrapolated(T_at(2.0, v), 2.0, p_work), T_at(2.0, v))
    got = fs.extrapolated(T_at(2.6, v), 2.6, p_work)
    want = T_at(2.9 + fs.config.drift_lead_s, v)
    np.testing.assert_allclose(got, want, atol=1e-12)
    fast = 10 * v
    fs.last_update = (3.0, T_at(3.0, fast))
    robot.time_s = 3.9
    got = fs.extrapolated(T_at(3.6, fast), 3.6, p_work)
    moved = np.linalg.norm(got[:3, 3] - T_at(3.6, fast)[:3, 3])
    assert moved == pytest.approx(fs.config.drift_max_m_s * (0.3 + fs.config.drift_lead_s))
    fs.last_update = (0.0, T_at(0.0, v))
    assert np.array_equal(fs.extrapolated(T_at(3.6, v), 3.6, p_work), T_at(3.6, v))


def test_an_engaged_extrapolation_never_carries_the_work_inwards():
    """With a held axis, the drift's move of the working point along it is dropped when it
    points in, kept when it points out, and the move across is kept either way."""
    import types

    from ta40_task.control.fixes import FixSource

    rng = np.random.default_rng(15)
    p_work = np.array([0.1, -0.2, 0.05])
    robot = types.SimpleNamespace(time_s=3.0)
    fs = FixSource(robot, None, FixConfig(), None, on_image_fault=lambda why: None)
    for _ in range(50):
        z = rng.normal(size=3)
        z /= np.linalg.norm(z)
        v = rng.uniform(-0.02, 0.02, size=3)  # below drift_max_m_s: not capped
        T_prev, T_new = np.eye(4), np.eye(4)
        T_prev[:3, 3] = rng.uniform(-1.0, 1.0, size=3)
        T_new[:3, 3] = T_prev[:3, 3] - v * 0.5  # the base sees the panel move by -v
        moves = []
        for held in (None, z):
            fs.last_update = (2.0, T_prev)
            got = fs.extrapolated(T_new, 2.5, p_work, held)
            p = np.append(p_work, 1.0)
            moves.append((np.linalg.inv(got) @ p - np.linalg.inv(T_new) @ p)[:3])
        free, held_move = moves
        np.testing.assert_allclose(free, v * (0.5 + fs.config.drift_lead_s), atol=1e-12)
        assert float(held_move @ z) == pytest.approx(min(float(free @ z), 0.0), abs=1e-12)
        across = free - float(free @ z) * z
        np.testing.assert_allclose(held_move - float(held_move @ z) * z, across, atol=1e-12)


def _fake_fix(T_panel_base, ok=True):
    import types

    from ta40_task.vision.pose import PoseStatus

    return types.SimpleNamespace(
        ok=ok, status=PoseStatus.OK if ok else PoseStatus.TOO_FEW_INLIERS,
        T_panel_base=T_panel_base if ok else np.full((4, 4), np.nan),
        panel=types.SimpleNamespace(T_left_panel=np.eye(4)), track=(), timings_ms={"total": 5.0},
        sigma_check_m=0.0005, sigma_base_pos_m=0.001,
    )  # fmt: skip


class _FakeTracker:
    def __init__(self, result, n_points=300):
        self.result, self.n_points, self.calls, self.resets = result, n_points, 0, 0

    @property
    def active(self):
        return self.n_points > 0

    def track(self, image, q, prior, p_work):
        self.calls += 1
        if not self.result.ok:
            self.n_points = 0
        return self.result

    def start(self, image, points):
        self.n_points = 300

    def reset(self):
        self.resets += 1
        self.n_points = 0


def _fix_source_with(tracker, stereo_result):
    """A ``FixSource`` on a fake arm and localiser at t = 5 s, its last fix 0.2 s before; it
    counts the stereo localisations asked for in ``stereo_calls``."""
    import types

    from ta40_task.control.fixes import FixSource

    frame = types.SimpleNamespace(image=None, left=None, right=None)
    robot = types.SimpleNamespace(
        time_s=5.0, capture_left=lambda: frame, capture_stereo=lambda: frame,
        read_joints=lambda: np.zeros(6),
    )  # fmt: skip

    def localise(*args, **kwargs):
        fs.stereo_calls += 1
        return stereo_result

    localiser = types.SimpleNamespace(localise=localise, left_matches=lambda *a: ())
    fs = FixSource(robot, localiser, FixConfig(), tracker, on_image_fault=lambda why: None)
    fs.stereo_calls = 0
    fs.last_fix_s = 4.8
    return fs


def test_on_the_fly_fixes_are_tracked_first_and_fall_back_to_stereo():
    """A good track is used (low latency, no stereo pair); a failed track is followed by a
    stereo localisation; a good track turned away by the gate is not (the stereo fix would be
    turned away too) and the tracker keeps its points."""
    from ta40_task.control.fixes import FixKind

    current = np.eye(4)
    p_work = np.zeros(3)
    near = np.eye(4)
    near[:3, 3] = (0.002, 0.0, 0.0)
    far = np.eye(4)
    far[:3, 3] = (0.05, 0.0, 0.0)  # beyond the gate 0.2 s after the last fix

    fs = _fix_source_with(_FakeTracker(_fake_fix(near)), _fake_fix(near))
    fix, latency, gated = fs.on_the_fly(current, p_work)
    assert fix is not None and not gated and latency == fs.config.track_latency_s
    assert fs.stereo_calls == 0 and fs.tracked == 1
    # The tracker's own time is the fix's; a refresh of its points comes after the estimate.
    assert fs.log[-1].kind is FixKind.TRACKED and fs.log[-1].processing_ms == 5.0

    fs = _fix_source_with(_FakeTracker(_fake_fix(near, ok=False)), _fake_fix(near))
    fix, latency, gated = fs.on_the_fly(current, p_work)
    assert fix is not None and not gated and latency == fs.config.localisation_latency_s
    assert fs.stereo_calls == 1 and fs.tracked == 0 and fs.log[-1].kind is FixKind.STEREO

    tracker = _FakeTracker(_fake_fix(far))
    fs = _fix_source_with(tracker, _fake_fix(far))
    fix, latency, gated = fs.on_the_fly(current, p_work)
    assert fix is None and gated and fs.stereo_calls == 0
    assert tracker.active and tracker.resets == 0 and fs.reloc_fails == 1
    # How far it would have moved the working point, for the supervisor to judge once its
    # processing is done; the next good fix clears it.
    assert fs.turned_away_m == pytest.approx(0.05) and latency == fs.config.track_latency_s
    assert fs.doubt_m == pytest.approx(0.05)  # the estimate may be that far off
    tracker.result = _fake_fix(near)
    fix, _, gated = fs.on_the_fly(current, p_work)
    assert fix is not None and fs.turned_away_m is None and fs.doubt_m == 0.0


@pytest.mark.parametrize(("z_mm", "doubt_mm", "inside"),
                         [(-5.0, 0.0, True), (5.0, 0.0, False), (20.0, 30.0, True),
                          (40.0, 30.0, False)])  # fmt: skip
def test_a_tool_may_be_in_its_interface_as_far_as_the_estimate_is_in_doubt(z_mm, doubt_mm, inside):
    from ta40_task.control.segment import _in_interface

    T_panel_iface = np.eye(4)
    T_panel_iface[:3, 3] = (0.3, 0.2, 0.12)
    T_panel_tool = T_panel_iface.copy()
    T_panel_tool[2, 3] += 1e-3 * z_mm  # along the interface's axis, out of the panel
    T_iface_panel = np.linalg.inv(T_panel_iface)
    assert _in_interface(T_panel_tool, T_iface_panel, 1e-3 * doubt_mm) is inside
    assert _in_interface(T_panel_tool, None, 1e-3 * doubt_mm) is False


def test_the_inward_axis_points_from_the_mouth_into_the_interface():
    """A point moved along it, seen from the base, goes deeper behind the mouth."""
    from scipy.spatial.transform import Rotation

    from ta40_task.control.segment import _in_interface, _inward_axis

    rng = np.random.default_rng(16)
    for _ in range(20):
        T_panel_iface, T_panel_base = np.eye(4), np.eye(4)
        T_panel_iface[:3, :3] = Rotation.random(random_state=rng).as_matrix()
        T_panel_iface[:3, 3] = rng.uniform(-0.5, 0.5, 3)
        T_panel_base[:3, :3] = Rotation.random(random_state=rng).as_matrix()
        T_panel_base[:3, 3] = rng.uniform(-2.0, 2.0, 3)
        T_iface_panel = np.linalg.inv(T_panel_iface)
        z_base = _inward_axis(T_panel_base, T_iface_panel)
        assert np.linalg.norm(z_base) == pytest.approx(1.0, abs=1e-12)
        T_base_tool = np.linalg.inv(T_panel_base) @ T_panel_iface  # at the mouth
        T_base_tool[:3, 3] += 0.01 * z_base
        T_panel_tool = T_panel_base @ T_base_tool
        assert (T_iface_panel @ T_panel_tool)[2, 3] == pytest.approx(-0.01, abs=1e-12)
        assert _in_interface(T_panel_tool, T_iface_panel)


def test_a_turns_fix_moves_the_working_point_across_the_tool_axis_only():
    """Held along the axis, the working point takes the fix's move across it, and the
    estimate's rotation is the fix's."""
    from scipy.spatial.transform import Rotation

    from ta40_task.control.segment import _held_along

    rng = np.random.default_rng(31)
    for _ in range(20):
        T_was, T_new = np.eye(4), np.eye(4)
        for T in (T_was, T_new):
            T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
            T[:3, 3] = rng.uniform(-2.0, 2.0, 3)
        p = np.append(rng.uniform(-0.5, 0.5, 3), 1.0)
        z = Rotation.random(random_state=rng).as_matrix()[:, 2]
        T_held = _held_along(T_new, T_was, p[:3], z)
        at_was, at_new = np.linalg.inv(T_was) @ p, np.linalg.inv(T_new) @ p
        at_held = np.linalg.inv(T_held) @ p
        moved = (at_new - at_was)[:3]
        np.testing.assert_allclose((at_held - at_was)[:3], moved - (moved @ z) * z, atol=1e-12)
        np.testing.assert_allclose(T_held[:3, :3], T_new[:3, :3], atol=1e-12)


def test_a_bad_camera_frame_is_logged_by_the_supervisor_of_the_run():
    """The fix source reports a bad frame to the executor, which logs it with the supervisor
    of the run under way (``run`` replaces it), as the cameras' HOLD."""
    import types

    from ta40_task.control.executor import Executor
    from ta40_task.control.supervisor import Decision, Phase, Supervisor

    robot = types.SimpleNamespace(time_s=7.0)
    ex = Executor(robot, None, None, None, None, np.eye(4), 0.5)
    ex._sup = Supervisor(ex.config.supervisor, 0)  # as a run starts
    ex.fix_source.on_image_fault("left camera black")
    (entry,) = ex.supervisor_log
    assert (entry.time_s, entry.phase, entry.decision) == (7.0, Phase.CAMERAS, Decision.HOLD)
    assert entry.reason == "left camera black"


@pytest.mark.parametrize("k_from_end", [0, 1, 3])
def test_a_blend_at_the_end_of_a_path_is_checked_for_as_long_as_it_runs(k_from_end):
    # At the path's end the loop holds its last sample while a blend runs on. A correction that
    # arrives while the arm still moves there would stop it dead; the check must see that.
    from ta40_task.control.executor import ExecutorConfig
    from ta40_task.kinematics.robot import TA40
    from ta40_task.motion.blend import blend_weights

    cfg = ExecutorConfig()
    dt = cfg.control_dt_s
    n = 40
    q_end = np.full(6, 0.3)
    q_from = np.repeat(q_end[None], n, axis=0)  # the path has arrived: at rest at its end
    v = 0.5 * np.asarray(TA40.qd_max_rad_s)  # yet the commands still move (a blend under way)
    q_sent = q_end - v * dt * np.array([[3.0], [2.0], [1.0]])
    q_to = q_from + 0.002
    k = n - 1 - k_from_end
    assert blend_weights(q_from, q_to, k, q_sent, TA40, dt, cfg.correction_time_s) is None
    # Joining the same commands smoothly is accepted.
    still = np.repeat(q_end[None], 3, axis=0)
    w = blend_weights(q_from, q_to, k, still, TA40, dt, cfg.correction_time_s)
    assert w is not None and w[0] == 0.0 and w[-1] == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("closing_mm_s", "expected_mm_s"),
    [(0.0, 50.0), (20.0, 50.0), (80.0, 120.0), (115.0, 172.5), (400.0, 200.0)],
)
def test_a_back_off_outruns_what_closes_in_on_the_tool(closing_mm_s, expected_mm_s):
    """A float being compressed faster than the usual retreat is left faster than it closes,
    within the arm's reach of speed."""
    from ta40_task.control.executor import ExecutorConfig

    cfg = ExecutorConfig()
    speed = cfg.retreat_speed(1e-3 * closing_mm_s)
    assert speed == pytest.approx(1e-3 * expected_mm_s)
    assert speed >= min(1e-3 * closing_mm_s, cfg.retreat_max_speed_m_s)


@pytest.mark.parametrize(
    ("engaged", "gust_mm_s", "current_mm_s", "expected_mm_s"),
    [(False, 0.0, 0.0, 50.0), (False, 99.0, 0.0, 148.5), (False, 40.0, 110.0, 165.0),
     (True, 99.0, 110.0, 50.0)],
)  # fmt: skip
def test_a_touch_out_of_the_interface_is_left_faster_than_the_gusts_seen(
    engaged, gust_mm_s, current_mm_s, expected_mm_s
):
    """Out of the interface (a touch while holding or approaching), the float reads no rate
    of closing, but the vehicle the gusts move brings the interface after the tool: the
    back-off leaves faster than the gusts seen (the median one, and one going on). Engaged,
    the float follows the vehicle and its own rate decides."""
    import types

    from ta40_task.control.execution import BackOff, Cause, ExecutionResult
    from ta40_task.control.executor import Executor
    from ta40_task.control.sea_state import SeaState
    from ta40_task.robot_interface import ToolReading

    tool = ToolReading(np.zeros(3), np.zeros(6), 3.0)
    robot = types.SimpleNamespace(time_s=3.0, read_tool=lambda: tool)
    ex = Executor(robot, None, None, None, None, np.eye(4), 0.5)
    ex._new_run(0)  # as a run starts
    sea = SeaState(20.0, 3, 1e-3 * gust_mm_s, 1e-3 * current_mm_s, 0.15, 30)
    ex.fix_source.sea_state = lambda p_work, config: sea
    seen = {}

    def retreat(*args, closing_m_s=0.0, **kw):
        seen["speed"] = ex.config.retreat_speed(closing_m_s)
        return ex._result(Cause.BACK_OFF, "stopped", np.eye(4), 0, aborted=True)

    ex._retreat = retreat
    back = BackOff(np.zeros(6), np.eye(4), "touched in free water (186 N, float 0 mm)")
    got = ex._back_off_and_decide(back, None, 0, None, 1, np.zeros(3), engaged=engaged)
    assert isinstance(got, ExecutionResult)
    assert seen["speed"] == pytest.approx(1e-3 * expected_mm_s)


class _ArmThrownOnThePanel:
    """A fake arm that follows every command exactly; from ``touch_step`` on, its float is
    pushed in 2 mm more every control step (a surge throwing the vehicle at the interface)."""

    def __init__(self, touch_step: int):
        self.time_s, self.steps, self.touch_step = 0.0, 0, touch_step
        self.q = np.zeros(6)

    def command_joints(self, q, qd=None):
        self.q = np.array(q, dtype=float)

    def advance(self, dt_s):
        self.time_s += dt_s
        self.steps += 1

    def read_joints(self):
        return self.q.copy()

    def read_tool(self):
        from ta40_task.robot_interface import ToolReading

        pushed = max(0, self.steps - self.touch_step) * 0.002
        return ToolReading(np.array([0.0, 0.0, -pushed]), np.zeros(6), self.time_s)


def test_a_watched_move_in_free_water_is_left_the_moment_the_tool_touches():
    """Moving at the hold, a tool thrown onto the interface stops the move at once: the
    move ends where it was commanded then, still moving (the retreat brakes it), and the
    compression's rate is known for the retreat to outrun it."""
    from ta40_task.control.executor import Executor
    from ta40_task.control.supervisor import Decision, EngagementMonitor, Supervisor

    robot = _ArmThrownOnThePanel(touch_step=10)
    ex = Executor(robot, None, None, None, None, np.eye(4), 0.5)
    ex._sup = Supervisor(ex.config.supervisor, 0)
    dt = ex.config.control_dt_s
    t = np.arange(60) * dt
    q = np.outer(t, np.full(6, 0.1))
    traj = JointTrajectory(t, q, np.full_like(q, 0.1), np.zeros_like(q))
    monitor = EngagementMonitor(ex.config.supervisor, robot.read_tool())
    got = ex._stream(traj, monitor)
    assert got.verdict.decision is Decision.BACK_OFF
    assert "touched in free water" in got.verdict.reason
    k = robot.steps - 1  # the float passes 3 mm on the second step after the touch
    assert k == 11 and np.array_equal(got.q, q[k]) and np.array_equal(got.qd, traj.qd[k])
    # 2 mm a step: the rate of the touch itself, not diluted by the readings before it.
    assert monitor.closing_m_s == pytest.approx(0.002 / dt, rel=1e-6)
    # Unwatched, the same move runs to its end.
    robot = _ArmThrownOnThePanel(touch_step=10)
    ex = Executor(robot, None, None, None, None, np.eye(4), 0.5)
    ex._sup = Supervisor(ex.config.supervisor, 0)
    got = ex._stream(traj)
    assert got.verdict.decision is Decision.GO and np.array_equal(got.q, q[-1]) and got.qd is None
