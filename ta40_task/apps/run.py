"""Episodes of a task on the simulated site, scored from ground truth (``ta40 run``)."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np

from ta40_task.apps.records import EpisodeRecord, FixScore, OutcomeClass, StepScore
from ta40_task.arm_model import load_arm_model
from ta40_task.config import EnvConfig, load_env
from ta40_task.control.executor import Executor, ExecutorConfig, Mode
from ta40_task.control.localiser import build_localiser
from ta40_task.fileio import write_atomic
from ta40_task.panel.cad import PanelCAD
from ta40_task.panel.interfaces import ToolKind
from ta40_task.robot_interface import (
    LeftImage,
    RobotInterface,
    RobotPassThrough,
    StereoPair,
    ToolReading,
)
from ta40_task.sim.truth import TruthKey
from ta40_task.tasks.schema import StepSpan, load_task
from ta40_task.vision.track import PanelTracker, TrackerConfig


class EpisodeRunner:
    """What every episode of one task on one site shares, built once: the environment, the
    program, the controller's model, the calibrated rig and the localiser (with its map).

    Args:
        env: Environment id, name, YAML path, or a loaded configuration.
        task: Task name or YAML path.
        cache_dir: Where textures, maps and calibrations are cached; None is the default.
        executor_config: Executor settings; None is the default.
        robot_model: A calibrated arm model (``ta40 calibrate``) for the controller; None is the
            nominal DH model.
        tracker_config: Settings of the panel tracker used between full localisations; None is
            the default.

    Raises:
        ConfigError: For a bad environment file.
        TaskFileError: For a bad task file.
        ArmModelError: For a bad arm model file.

    The runner holds a physics client of its own (its plan checker): ``close()`` it (it is a
    context manager).
    """

    def __init__(
        self,
        env: str | Path | EnvConfig,
        task: str | Path,
        *,
        cache_dir: Path | None = None,
        executor_config: ExecutorConfig | None = None,
        robot_model: Path | None = None,
        tracker_config: TrackerConfig | None = None,
    ) -> None:
        from ta40_task.sim.calibration_site import calibration_for_env
        from ta40_task.sim.urdf import robot_with_tool
        from ta40_task.sim.world import default_cache_dir

        t0 = time.perf_counter()
        self.cfg = env if isinstance(env, EnvConfig) else load_env(env)
        self.program = load_task(task)
        self.cache_dir = cache_dir or default_cache_dir()
        self.tool = ToolKind(self.program.tool.value)
        self.model = robot_with_tool(self.tool)
        frame_errors = load_arm_model(robot_model) if robot_model is not None else None
        self.model = self.model.with_frame_errors(frame_errors)
        # The hand-eye is solved with the forward kinematics the controller uses: a hand-eye
        # found with the nominal model has soaked up part of the arm's errors.
        self.calib = calibration_for_env(self.cfg, seed=0, frame_errors=frame_errors)
        self.cad = PanelCAD.from_config(self.cfg)
        self.localiser = build_localiser(self.cad, self.calib, self.model, self.cache_dir)
        self.executor_config = executor_config or ExecutorConfig()
        self.tracker_config = tracker_config or TrackerConfig()
        self.T_world_panel = self.cfg.site.panel.T_world_panel.T
        self.T_panel_dock = np.linalg.inv(self.T_world_panel) @ self.cfg.rov.T_world_dock.T
        from ta40_task.sim.plan_check import CadPlanChecker

        self.plan_checker = CadPlanChecker(self.cfg, self.tool, self.cache_dir)
        """Checks the executor's plans against the site's CAD (its own PyBullet client)."""
        self.setup_s = time.perf_counter() - t0
        """Wall time spent building what the episodes share, seconds."""
        self.truth_reads: dict[str, int] = {}
        """Who opened the sealed ground truth during the last episode, and how often
        (``ta40_task.sim.truth``): the oracle only in ``Mode.ORACLE``."""

    def run(
        self,
        seed: int,
        mode: Mode,
        *,
        gui: bool = False,
        wrap: Callable[[RobotInterface], RobotInterface] | None = None,
        video: Path | None = None,
    ) -> EpisodeRecord:
        """Run one seeded episode and score it.

        Args:
            seed: Seeds the docking offset, the drift and the sensor noise.
            mode: Where the executor's base pose comes from.
            gui: Show PyBullet's GUI.
            wrap: Wraps the robot interface the executor drives (e.g. to record commands).
            video: Film the episode from a camera behind the ROV into this MP4 file (written
                only if the episode completes; the film does not change the episode).

        Returns:
            The episode's record, scored from ground truth.
        """
        if video is not None:
            out: list[EpisodeRecord] = []
            write_atomic(video, lambda p: out.append(self._run(seed, mode, gui, wrap, p)))
            return out[0]
        return self._run(seed, mode, gui, wrap, None)

    def _run(self, seed, mode, gui, wrap, video_tmp: Path | None) -> EpisodeRecord:
        from ta40_task.env import ActionMode, EnvRobot, SubseaPanelEnv

        t0 = time.perf_counter()
        T_panel_world = np.linalg.inv(self.T_world_panel)
        env = SubseaPanelEnv(
            self.cfg, self.program.source, action_mode=ActionMode.JOINT_DELTA.value,
            control_hz=1.0 / self.executor_config.control_dt_s,
            render_mode="human" if gui else None, localise_on_reset=False,
            cache_dir=self.cache_dir,
        )  # fmt: skip
        try:
            obs, _ = env.reset(seed=int(seed))
            w = env.world
            # While the controller runs, the world's truth is sealed: only the oracle (in ORACLE
            # mode alone), the environment's own scoring and the film hold its key.
            with env.sealed() as truth:

                def oracle() -> np.ndarray:
                    with truth.open("oracle"):
                        return T_panel_world @ w.true_T_world_base()

                timed = _Timed(EnvRobot(env, obs))
                robot: RobotInterface = timed
                film = None
                if video_tmp is not None:
                    film = robot = _Film(robot, w, truth, video_tmp,
                                         self.program.success.interface)  # fmt: skip
                if wrap is not None:
                    robot = wrap(robot)
                ex = Executor(
                    robot, self.model, self.localiser, self.cad, self.calib, self.T_panel_dock,
                    self.cfg.cameras.survey_distance_m, self.executor_config,
                    base_oracle=oracle if mode is Mode.ORACLE else None,
                    tracker=PanelTracker(
                        self.calib, self.localiser.map, self.model, self.tracker_config,
                        self.localiser.config,
                    ),
                    plan_checker=self.plan_checker,
                )  # fmt: skip
                if film is not None:
                    film.decisions = lambda: ex.supervisor_log
                t_run = time.perf_counter()
                try:
                    result = ex.run(self.program, mode)
                finally:
                    if film is not None:
                        film.close()
                run_s = time.perf_counter() - t_run
            self.truth_reads = dict(truth.reads)
            record = self._record(w, result, mode, seed, T_panel_world)
            times = w.wall_times
        finally:
            env.close()
        wall = time.perf_counter() - t0
        images_s = times.render_s + times.composite_s + times.water_s
        return dataclasses.replace(
            record, wall_time_s=wall, real_time_factor=record.sim_time_s / wall,
            wall_breakdown_s={
                "physics": times.physics_s,
                "render": times.render_s,
                "composite": times.composite_s,
                "water": times.water_s,
                "sim_other": timed.robot_s - times.physics_s - images_s,
                "controller": run_s - timed.robot_s,
                "setup_and_scoring": wall - run_s,
            },
        )  # fmt: skip

    def close(self) -> None:
        """Release the plan checker's physics client; safe to call more than once."""
        self.plan_checker.close()

    def __enter__(self) -> EpisodeRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @staticmethod
    def _clear_of_panel(w) -> bool:
        """Ground truth: the tool is out of every interface and the arm touches nothing of the
        site."""
        for entry in w.interfaces.values():
            T_iface_tool = entry["T_iface_world"] @ w.true_T_world_tool()
            if T_iface_tool[2, 3] < 0.02 and np.hypot(*T_iface_tool[:2, 3]) < 0.1:
                return False
        return not w.touching_site()

    def _steps(self, w, result) -> list[tuple[StepSpan, object, bool]]:
        """Each step, its outcome from ground truth at the end (``sim.scoring.step_outcome``), and
        whether it was carried out."""
        from ta40_task.sim.scoring import step_outcome

        return [(span, step_outcome(w, self.program, span), result.segments_done >= span.stop)
                for span in self.program.spans]  # fmt: skip

    def _record(
        self, w, result, mode: Mode, seed: int, T_panel_world: np.ndarray
    ) -> EpisodeRecord:
        """The episode's record, scored from the world's ground truth (no wall times yet)."""
        T_true = T_panel_world @ w.true_T_world_base()
        base_err = 1e3 * float(np.linalg.norm(result.T_panel_base[:3, 3] - T_true[:3, 3]))
        crit = self.program.success
        steps = self._steps(w, result)
        outcome = steps[-1][1]
        # No lateral error for a valve: None is strict JSON, NaN is not.
        final_err = 1e3 * outcome.lateral_error_m if crit.kind == "hot_stab" else None
        success = result.completed and all(done and out.success for _, out, done in steps)
        if success:
            reason = "none"
        elif not result.completed:
            reason = result.cause.value
        elif outcome.damaged:
            reason = "collision"
        else:
            reason = "tolerance"
        clear = self._clear_of_panel(w)
        if outcome.damaged:
            outcome_class = OutcomeClass.DAMAGED
        elif success:
            outcome_class = OutcomeClass.SUCCESS
        elif result.aborted and clear:
            outcome_class = OutcomeClass.ABORTED
        else:
            outcome_class = OutcomeClass.FAILED
        # Each accepted fix against the true base at its time: at the base and at the interface.
        t_log, T_log = w.true_base_trajectory()
        p_iface = self.cad.interfaces[crit.interface].T_panel_iface[:3, 3]
        fixes = []
        for f in result.fixes:
            k = min(int(np.searchsorted(t_log, f.time_s - 1e-9)), len(t_log) - 1)
            T_at = T_panel_world @ T_log[k]
            T_est = f.T_panel_base
            E = T_at @ np.linalg.inv(T_est)
            fixes.append(FixScore(
                t_s=float(f.time_s), kind=f.kind,
                base_err_mm=1e3 * float(np.linalg.norm(T_est[:3, 3] - T_at[:3, 3])),
                iface_err_mm=1e3 * float(np.linalg.norm(E[:3, :3] @ p_iface + E[:3, 3]
                                                        - p_iface)),
            ))  # fmt: skip
        rel = np.linalg.inv(T_log[0]) @ T_log
        drift_rms_mm = 1e3 * float(np.sqrt(np.mean(np.sum(rel[:, :3, 3] ** 2, axis=-1))))
        speed_max = _max_speed_mm_s(t_log, T_log[:, :3, 3])
        return EpisodeRecord(
            env=self.cfg.id, task=self.program.name, seed=int(seed), mode=mode,
            success=bool(success), reason=reason, detail=result.detail,
            outcome_class=outcome_class, true_clear_of_panel=clear,
            retries=result.retries, retry_time_s=result.retry_time_s,
            decisions=tuple(result.decisions), seat_checks=tuple(result.seat_checks),
            base_err_mm=base_err, final_err_mm=final_err, outcome=dataclasses.asdict(outcome),
            steps=tuple(StepScore(span.name, span.interface, done, bool(done and out.success),
                                  dataclasses.asdict(out)) for span, out, done in steps),
            true_docking_offset=tuple(w.true_docking_offset.tolist()), drift_rms_mm=drift_rms_mm,
            true_drift_speed_max_mm_s=speed_max, fixes=tuple(fixes), sim_time_s=w.time_s,
            relocalisations=result.relocalisations,
            localisation_failures=result.localisation_failures, tracked_fixes=result.tracked,
            true_faults=tuple(w.true_fault_log()), setup_s=self.setup_s,
            # Wall time, so kept apart from the fixes (which a seed reproduces exactly).
            fix_processing_ms=tuple(f.processing_ms for f in result.fixes),
            fix_refresh_ms=tuple(f.refresh_ms for f in result.fixes),
        )  # fmt: skip


DRIFT_SPEED_WINDOW_S = 0.5
"""The base's drift speed is measured over this window (the vehicle's own response time)."""


def _max_speed_mm_s(t_s: np.ndarray, p_m: np.ndarray) -> float:
    """Largest speed of the base over the episode, mm/s, from its positions ``p_m`` (n, 3)
    at times ``t_s`` (n,), each over ``DRIFT_SPEED_WINDOW_S``."""
    t = np.asarray(t_s, dtype=float)
    if len(t) < 2 or t[-1] - t[0] < DRIFT_SPEED_WINDOW_S:
        return 0.0
    k = np.searchsorted(t, t + DRIFT_SPEED_WINDOW_S)
    ok = k < len(t)
    d = np.linalg.norm(p_m[k[ok]] - p_m[ok], axis=-1) / (t[k[ok]] - t[ok])
    return 1e3 * float(d.max())


def run_episode(
    env: str, task: str | Path, seed: int, mode: Mode, *, gui: bool = False,
    video: Path | None = None, robot_model: Path | None = None,
) -> EpisodeRecord:  # fmt: skip
    """Run one seeded episode and score it (see ``EpisodeRunner``)."""
    with EpisodeRunner(env, task, robot_model=robot_model) as runner:
        return runner.run(seed, mode, gui=gui, video=video)


class _Timed(RobotPassThrough):
    """Adds up the wall time spent inside the robot interface (``robot_s``): the simulator's
    side of an episode, the rest being the controller's."""

    def __init__(self, robot: RobotInterface) -> None:
        super().__init__(robot)
        self.robot_s = 0.0

    def _timed(self, fn, *args):
        t0 = time.perf_counter()
        try:
            return fn(*args)
        finally:
            self.robot_s += time.perf_counter() - t0

    def read_joints(self) -> np.ndarray:
        return self._timed(self._robot.read_joints)

    def command_joints(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        self._timed(self._robot.command_joints, q, qd)

    def read_tool(self) -> ToolReading:
        return self._timed(self._robot.read_tool)

    def capture_stereo(self) -> StereoPair:
        return self._timed(self._robot.capture_stereo)

    def capture_left(self) -> LeftImage:
        return self._timed(self._robot.capture_left)

    def advance(self, dt_s: float) -> None:
        self._timed(self._robot.advance, dt_s)


VIDEO_FPS = 10.0


class _Film(RobotPassThrough):
    """Films the episode about every ``1 / VIDEO_FPS`` of simulated time, at the controller's
    steps: the site from behind the ROV (``SubseaWorld.external_view``) beside the last image
    the left wrist camera gave the controller, with the supervisor's phase and last decision,
    the tool's stroke and load as the controller read them, and the injected faults active
    (ground truth: the film is for people, never for the controller)."""

    def __init__(self, robot: RobotInterface, world, truth: TruthKey, path: Path,
                 interface: str) -> None:  # fmt: skip
        super().__init__(robot)
        self._world = world
        self._truth = truth
        self._interface = interface
        self.decisions: Callable[[], Sequence] = tuple
        """The supervisor's log so far (set once the executor exists)."""
        self._left: np.ndarray | None = None
        self._tool: ToolReading | None = None
        first = self._frame()
        h, w = first.shape[:2]
        self._writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), VIDEO_FPS,
                                       (w, h))  # fmt: skip
        if not self._writer.isOpened():
            raise OSError(f"{path}: cannot open a video writer")
        self._next_s = 0.0
        self._write(first)

    def capture_stereo(self) -> StereoPair:
        pair = self._robot.capture_stereo()
        self._left = pair.left
        return pair

    def capture_left(self) -> LeftImage:
        frame = self._robot.capture_left()
        self._left = frame.image
        return frame

    def read_tool(self) -> ToolReading:
        self._tool = self._robot.read_tool()
        return self._tool

    def _frame(self) -> np.ndarray:
        with self._truth.open("film"):
            site = self._world.external_view(self._interface)
            active = [e["kind"] for e in self._world.true_fault_log()
                      if e["start_s"] <= self._world.time_s
                      and (e["end_s"] is None or self._world.time_s < e["end_s"])]  # fmt: skip
        h, w = site.shape[:2]
        left = np.zeros_like(site) if self._left is None else cv2.resize(self._left, (w, h))
        frame = np.ascontiguousarray(np.hstack([site, left]))
        t = self._world.time_s
        log = self.decisions()
        lines = [f"t {t:5.1f} s"]
        if log:
            d = log[-1]
            lines.append(f"{d.phase.value}: {d.decision.value} ({d.time_s:.1f} s)")
            lines.append(d.reason[:60])
        if self._tool is not None:
            s, f = 1e3 * self._tool.stroke_m, self._tool.wrench[:3]
            lines.append(f"stroke {s[0]:+5.1f} {s[1]:+5.1f} {s[2]:+5.1f} mm")
            lines.append(f"load {f[0]:+5.0f} {f[1]:+5.0f} {f[2]:+5.0f} N")
        if active:
            lines.append("fault: " + ", ".join(active))
        for k, text in enumerate(lines):
            y = 22 + 22 * k
            cv2.putText(frame, text, (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 3)
            cv2.putText(frame, text, (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1)
        return frame

    def _write(self, rgb: np.ndarray) -> None:
        self._writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        self._next_s += 1.0 / VIDEO_FPS

    def advance(self, dt_s: float) -> None:
        # Never split the controller's step: filming must not change the episode.
        self._robot.advance(dt_s)
        while self._next_s <= self._robot.time_s + 1e-9:
            self._write(self._frame())

    def close(self) -> None:
        self._writer.release()
