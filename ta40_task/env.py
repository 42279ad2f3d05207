"""A Gymnasium environment of the TA-40 at the subsea panel, for RL and scripted users alike.

One environment id per file in ``envs/``, prefixed ``ta40_task/``::

    import gymnasium as gym
    env = gym.make("ta40_task.env:ta40_task/SubseaPanel-v0")   # imports this module itself

(Gymnasium 1.x no longer loads plugins from package entry points, so the module goes in the id;
``import ta40_task.env`` and then ``gym.make("ta40_task/SubseaPanel-v0")`` works too.)

Each ``reset`` builds a new episode of the site (docking offset and drift drawn from the seed)
with the arm at the survey pose. With ``localise_on_reset`` the wrist cameras localise the base
there, and the observations' tool pose is in that estimated panel frame; no ground truth is in an
observation. Privileged values are in ``info``, under names starting ``true_``.

Observation (``Dict``; float64 unless noted):

==============  ==============  ======  =================================================
key             shape           unit    meaning
==============  ==============  ======  =================================================
``q``           (6,)            rad     joint encoder readings
``qd``          (6,)            rad/s   encoder change over the last control period
``tool_pose``   (6,)            m, rad  tool (TCP) in the estimated panel frame: position,
                                        then rotation vector
``left``        (480, 640, 3)   uint8   left wrist image (``obs_mode="stereo"`` only)
``right``       (480, 640, 3)   uint8   right wrist image (``obs_mode="stereo"`` only)
==============  ==============  ======  =================================================

Action: ``Box(-1, 1, (6,))``, clipped, scaled by ``action_mode``:

==================  =====================================================================
mode                the six values, times their scale
==================  =====================================================================
``joint_velocity``  joint velocities, times each joint's speed limit (rad/s)
``joint_delta``     change of the joint goal this period, times speed limit / control rate
``tool_delta``      tool motion in the estimated panel frame this period: x, y, z times
                    ``TOOL_SPEED_M_S`` / rate (m), then a rotation vector times
                    ``TOOL_RATE_RAD_S`` / rate (rad); solved by IK, held if out of reach
==================  =====================================================================

Joint goals are clipped to the joint limits. Reward: ``dense`` is minus the tool's true distance
to the program's final pose (m) minus 0.1 times its angle (rad); ``sparse`` is 1 on success.
Both lose 1 on damage. ``terminated`` on success or damage; ``truncated`` comes from the
``TimeLimit`` of the registration.
"""

from __future__ import annotations

import contextlib
import enum
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from scipy.spatial.transform import Rotation

from ta40_task.assets import envs_dir
from ta40_task.config import EnvConfig, load_env
from ta40_task.kinematics import fk, ik
from ta40_task.kinematics.se3 import pose_error
from ta40_task.panel.cad import PanelCAD
from ta40_task.panel.interfaces import ToolKind
from ta40_task.robot_interface import LeftImage, StereoPair, ToolReading
from ta40_task.sim.scoring import step_outcome
from ta40_task.sim.truth import TruthKey
from ta40_task.tasks.plan import check_frames, pose_in_panel
from ta40_task.tasks.schema import Line, load_task

TOOL_SPEED_M_S = 0.1
"""Tool speed of a full ``tool_delta`` action."""
TOOL_RATE_RAD_S = 0.3
"""Tool rotation rate of a full ``tool_delta`` action."""
MAX_EPISODE_S = 60.0
"""Simulated time after which a registered environment truncates an episode."""
DEFAULT_CONTROL_HZ = 10.0
POSE_BOUND = np.array([5.0, 5.0, 5.0, math.pi, math.pi, math.pi])
"""Bounds of the tool pose observation: metres (the site is smaller), rotation vector (rad)."""


class ObsMode(str, enum.Enum):
    """What the observations carry."""

    STATE = "state"
    STEREO = "stereo"


class ActionMode(str, enum.Enum):
    """What the actions command."""

    JOINT_VELOCITY = "joint_velocity"
    JOINT_DELTA = "joint_delta"
    TOOL_DELTA = "tool_delta"


class RewardType(str, enum.Enum):
    """Reward shaping."""

    DENSE = "dense"
    SPARSE = "sparse"


def _enum(kind: type[enum.Enum], value: object, name: str) -> Any:
    try:
        return kind(value)
    except ValueError:
        raise ValueError(
            f"{name}: expected one of {[m.value for m in kind]}, got {value!r}"
        ) from None


class SubseaPanelEnv(gym.Env):
    """The TA-40 at the subsea panel (see the module docstring for spaces and rewards).

    Args:
        env: Environment id, name, YAML path, or a loaded configuration.
        task: Task program name or path; None is the environment's own task.
        obs_mode: ``"state"`` or ``"stereo"``.
        action_mode: ``"joint_velocity"``, ``"joint_delta"`` or ``"tool_delta"``.
        reward_type: ``"dense"`` or ``"sparse"``.
        control_hz: Control rate: one ``step`` is ``1 / control_hz`` of simulated time.
        render_mode: ``"rgb_array"`` (an onlooker's view) or ``"human"`` (PyBullet's GUI).
        localise_on_reset: Localise the base with the wrist cameras at reset; otherwise the
            estimate is the nominal docking pose.
        cache_dir: Where textures, maps and calibrations are cached; None is the default.

    Raises:
        ValueError: For a bad argument, naming it.
        DisplayUnavailableError: For ``render_mode="human"`` without a display (``reset``
            raises it too if the display has gone since).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(
        self,
        env: str | Path | EnvConfig = "subsea_panel",
        task: str | Path | None = None,
        *,
        obs_mode: str = "state",
        action_mode: str = "joint_delta",
        reward_type: str = "dense",
        control_hz: float = DEFAULT_CONTROL_HZ,
        render_mode: str | None = None,
        localise_on_reset: bool = True,
        cache_dir: Path | None = None,
    ) -> None:
        from ta40_task.sim.urdf import robot_with_tool
        from ta40_task.sim.world import default_cache_dir

        self.obs_mode = _enum(ObsMode, obs_mode, "obs_mode")
        self.action_mode = _enum(ActionMode, action_mode, "action_mode")
        self.reward_type = _enum(RewardType, reward_type, "reward_type")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: expected one of {self.metadata['render_modes']} "
                             f"or None, got {render_mode!r}")  # fmt: skip
        if not (isinstance(control_hz, int | float) and 1.0 <= control_hz <= 240.0):
            raise ValueError(f"control_hz: expected 1..240, got {control_hz!r}")
        if render_mode == "human":
            from ta40_task.sim.bullet import require_display

            require_display()  # before anything is built: reset() would only fail later
        self.render_mode = render_mode
        self.cfg = env if isinstance(env, EnvConfig) else load_env(env)
        self.program = load_task(task if task is not None else self.cfg.task.value)
        self.tool = ToolKind(self.program.tool.value)
        self.model = robot_with_tool(self.tool)
        self.cad = PanelCAD.from_config(self.cfg)
        check_frames(self.program, self.cad)
        self.cache_dir = cache_dir or default_cache_dir()
        self.localise_on_reset = bool(localise_on_reset)
        self.control_hz = float(control_hz)
        dt_phys = self.cfg.physics.time_step_s
        self._substeps = max(1, round(1.0 / (self.control_hz * dt_phys)))
        self.control_period_s = self._substeps * dt_phys
        """Simulated time of one step, seconds (a whole number of physics steps)."""
        self.T_world_panel = self.cfg.site.panel.T_world_panel.T
        self._T_panel_world = np.linalg.inv(self.T_world_panel)
        self.T_panel_dock = self._T_panel_world @ self.cfg.rov.T_world_dock.T
        lines = [s for s in self.program.segments if isinstance(s, Line)]
        final = lines[-1].to if lines else self.program.segments[-1].to
        self.T_panel_goal = pose_in_panel(self.program.poses[final], self.cad)
        """The program's final tool pose, the reward's target, (4, 4), panel frame."""

        m = self.model
        q_lo, q_hi = np.asarray(m.q_min) - 0.05, np.asarray(m.q_max) + 0.05
        v = 3.0 * np.asarray(m.qd_max_rad_s)
        obs = {
            "q": spaces.Box(q_lo, q_hi, dtype=np.float64),
            "qd": spaces.Box(-v, v, dtype=np.float64),
            "tool_pose": spaces.Box(-POSE_BOUND, POSE_BOUND, dtype=np.float64),
        }
        if self.obs_mode is ObsMode.STEREO:
            c = self.cfg.cameras.left
            shape = (c.height_px, c.width_px, 3)
            obs["left"] = spaces.Box(0, 255, shape, dtype=np.uint8)
            obs["right"] = spaces.Box(0, 255, shape, dtype=np.uint8)
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(-1.0, 1.0, (6,), dtype=np.float32)
        self._world = None
        self._truth_key: TruthKey | None = None
        self._localiser = None
        self._calib = None

    # --- episode ----------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start an episode: a new docking and drift (from ``seed``), the arm at the survey pose.

        Args:
            seed: Seeds the episode; None continues the environment's generator.
            options: Unused.

        Returns:
            The first observation and its info.
        """
        from ta40_task.sim.world import SubseaWorld

        super().reset(seed=seed)
        world_seed = int(seed) if seed is not None else int(self.np_random.integers(2**31 - 1))
        self._close_world()
        self._world = SubseaWorld(
            self.cfg, world_seed, tool=self.tool, gui=self.render_mode == "human",
            cache_dir=self.cache_dir,
        )  # fmt: skip
        self.world_seed = world_seed
        self._q_enc = self._world.read_joints()
        self._qd = np.zeros(6)
        self._q_goal = self._q_enc.copy()
        self.T_panel_base_est = self.T_panel_dock.copy()
        self._localised = False
        if self.localise_on_reset:
            fix = self._ensure_localiser().localise(*self._capture(), self._q_enc)
            if fix.ok:
                self.T_panel_base_est = fix.T_panel_base
                self._localised = True
        self._evaluate()
        return self._observation(), self._info()

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Apply one action for one control period.

        Returns:
            ``(observation, reward, terminated, truncated, info)``; ``truncated`` is always
            False here (the registration's ``TimeLimit`` sets it).
        """
        if self._world is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = np.clip(np.asarray(action, dtype=float).reshape(6), -1.0, 1.0)
        m = self.model
        vmax = np.asarray(m.qd_max_rad_s)
        if self.action_mode is ActionMode.JOINT_VELOCITY:
            self._world.command_velocities(a * vmax)
            self._q_goal = self._q_enc
        elif self.action_mode is ActionMode.JOINT_DELTA:
            self._command(self._q_goal + a * vmax / self.control_hz)
        else:
            self._tool_delta(a)
        self._world.step(self._substeps)
        q = self._world.read_joints()
        self._qd = (q - self._q_enc) / self.control_period_s
        self._q_enc = q
        with self._scoring():
            self._evaluate()
            reward, terminated = self._score()
            info = self._info()
        return self._observation(), reward, terminated, False, info

    @contextlib.contextmanager
    def sealed(self) -> Iterator[TruthKey]:
        """Seal this episode's ground truth while a controller runs (``SubseaWorld.sealed``):
        the world's truth accessors raise meanwhile, except for the holder of the key this
        yields. ``step`` still scores every step (reward and ``info``), as the simulator.

        Raises:
            gymnasium.error.ResetNeeded: Before ``reset``.
        """
        with self.world.sealed() as key:
            self._truth_key = key
            try:
                yield key
            finally:
                self._truth_key = None

    def _scoring(self) -> contextlib.AbstractContextManager[None]:
        """The simulator's own reads of the truth, to score a step: open under a seal."""
        if self._truth_key is None:
            return contextlib.nullcontext()
        return self._truth_key.open("env.step")

    def _command(self, q_goal: np.ndarray) -> None:
        q_goal = np.clip(q_goal, self.model.q_min, self.model.q_max)
        qd = (q_goal - self._q_goal) / self.control_period_s
        self._q_goal = q_goal
        self._world.command_joints(q_goal, qd)

    def _tool_delta(self, a: np.ndarray) -> None:
        T_base_tool = fk(self._q_goal, self.model) @ self.model.tool
        T_panel_tool = self.T_panel_base_est @ T_base_tool
        step = T_panel_tool.copy()
        step[:3, 3] += a[:3] * TOOL_SPEED_M_S / self.control_hz
        turn = Rotation.from_rotvec(a[3:] * TOOL_RATE_RAD_S / self.control_hz).as_matrix()
        step[:3, :3] = turn @ T_panel_tool[:3, :3]
        T_goal = np.linalg.inv(self.T_panel_base_est) @ step @ np.linalg.inv(self.model.tool)
        sol = ik(T_goal, self._q_goal, self.model)
        self._command(sol.q if sol.ok else self._q_goal)

    # --- what the robot offers (for the executor acting through the env) --------------------

    def capture_stereo(self) -> StereoPair:
        """A stereo pair from the wrist cameras, as the robot would give it (no truth)."""
        if self._world is None:
            raise gym.error.ResetNeeded("call reset() before capture_stereo()")
        left, right = self._capture()
        return StereoPair(left, right, self._world.time_s)

    def read_tool(self) -> ToolReading:
        """The tool's float stroke and wrist force/torque, as the robot would give them."""
        if self._world is None:
            raise gym.error.ResetNeeded("call reset() before read_tool()")
        return self._world.read_tool()

    def capture_left(self) -> LeftImage:
        """An image from the left wrist camera alone, as the robot would give it (no truth)."""
        if self._world is None:
            raise gym.error.ResetNeeded("call reset() before capture_left()")
        return LeftImage(self._world.capture_left(water=True).rgb, self._world.time_s)

    def _capture(self) -> tuple[np.ndarray, np.ndarray]:
        frame = self._world.capture_stereo(water=True)
        return frame.left.rgb, frame.right.rgb

    @property
    def world(self):
        """The simulated site of this episode (``SubseaWorld``, ground truth): for scoring,
        videos and diagnostics, never for control."""
        if self._world is None:
            raise gym.error.ResetNeeded("call reset() first")
        return self._world

    @property
    def time_s(self) -> float:
        """Simulated time since the episode started, seconds."""
        return 0.0 if self._world is None else self._world.time_s

    # --- observation, reward, info ------------------------------------------------------------

    def _observation(self) -> dict[str, np.ndarray]:
        T_panel_tool = self.T_panel_base_est @ fk(self._q_enc, self.model) @ self.model.tool
        pose = np.concatenate(
            # A product of rigid transforms: SciPy's orthogonality check would find it valid.
            [T_panel_tool[:3, 3],
             Rotation.from_matrix(T_panel_tool[:3, :3], assume_valid=True).as_rotvec()]
        )
        obs = {"q": self._q_enc.copy(), "qd": self._qd.copy(), "tool_pose": pose}
        if self.obs_mode is ObsMode.STEREO:
            obs["left"], obs["right"] = self._capture()
        return obs

    def _evaluate(self) -> None:
        """Score the state once a step, from ground truth; reward and info both read it."""
        T_world_tool = self._world.true_T_world_tool()
        outs = self._outcomes(T_world_tool)
        T_panel_tool = self._T_panel_world @ T_world_tool
        d_pos, d_rot = pose_error(T_panel_tool, self.T_panel_goal)
        self._goal_err = (float(d_pos), float(d_rot))
        # A multi-step program succeeds when every interface it works on is in its goal state.
        self._success = all(bool(o.success) for o in outs)
        self._damaged = any(bool(o.damaged) for o in outs)

    def _outcomes(self, T_world_tool: np.ndarray | None = None) -> list:
        """Each interface's outcome, in the order the program first reaches them
        (``T_world_tool``: the true tool pose now if already read)."""
        spans = {}
        for span in self.program.spans:
            spans.setdefault(span.interface, span)
        return [step_outcome(self._world, self.program, s, T_world_tool) for s in spans.values()]

    def _outcome(self):
        return self._outcomes()[-1]

    def _score(self) -> tuple[float, bool]:
        if self.reward_type is RewardType.DENSE:
            d_pos, d_rot = self._goal_err
            reward = -d_pos - 0.1 * d_rot
        else:
            reward = 1.0 if self._success else 0.0
        if self._damaged:
            reward -= 1.0
        return float(reward), self._success or self._damaged

    def _info(self) -> dict[str, Any]:
        w = self._world
        T_true = self._T_panel_world @ w.true_T_world_base()
        d_pos, d_rot = self._goal_err
        return {
            "is_success": self._success,
            "damaged": self._damaged,
            "localised": self._localised,
            "sim_time_s": w.time_s,
            "seed": self.world_seed,
            "true_docking_offset": w.true_docking_offset,
            "true_T_panel_base": T_true,
            "true_base_err_m": float(np.linalg.norm(T_true[:3, 3] - self.T_panel_base_est[:3, 3])),
            "true_goal_pos_err_m": d_pos,
            "true_goal_rot_err_rad": d_rot,
            "true_max_force_n": float(w.max_contact_force_n),
        }

    def outcome(self):
        """The episode's scored outcome so far (``HotStabOutcome`` or ``ValveOutcome``), from
        ground truth: for scoring, never for control."""
        if self._world is None:
            raise gym.error.ResetNeeded("call reset() first")
        return self._outcome()

    # --- rendering and lifetime ------------------------------------------------------------------

    def render(self) -> np.ndarray | None:
        """``rgb_array``: an onlooker's view of the interface, (480, 640, 3) uint8. ``human``:
        the GUI draws itself; returns None."""
        if self._world is None or self.render_mode != "rgb_array":
            return None
        return self._world.external_view(self.program.success.interface)

    def _ensure_localiser(self):
        if self._localiser is None:
            from ta40_task.control.localiser import build_localiser
            from ta40_task.sim.calibration_site import calibration_for_env

            self._calib = calibration_for_env(self.cfg, seed=0)
            self._localiser = build_localiser(self.cad, self._calib, self.model, self.cache_dir)
        return self._localiser

    def _close_world(self) -> None:
        if self._world is not None:
            self._world.close()
            self._world = None

    def close(self) -> None:
        """Release the simulator; safe to call more than once."""
        self._close_world()
        super().close()


def env_ids() -> dict[str, str]:
    """Registered id (``ta40_task/<id>``) -> environment file stem, for every packaged file."""
    import yaml

    ids = {}
    for path in sorted(envs_dir().glob("*.yaml")):
        raw = yaml.safe_load(path.read_text())
        ids[f"ta40_task/{raw['id']}"] = path.stem
    return ids


def register_envs() -> None:
    """Register one Gymnasium id per packaged environment file (idempotent)."""
    for env_id, stem in env_ids().items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="ta40_task.env:SubseaPanelEnv",
            kwargs={"env": stem},
            max_episode_steps=math.ceil(MAX_EPISODE_S * DEFAULT_CONTROL_HZ),
        )


register_envs()


class EnvRobot:
    """The ``RobotInterface`` of a ``SubseaPanelEnv`` in ``joint_delta`` mode: every command
    goes through ``env.step``, so the executor acts on the environment as a scripted policy.

    Args:
        env: The environment (or a wrapper of it), just reset.
        observation: The observation ``reset`` returned.
    """

    def __init__(self, env: gym.Env, observation: dict[str, np.ndarray]) -> None:
        self._env = env
        self._u: SubseaPanelEnv = env.unwrapped
        if self._u.action_mode is not ActionMode.JOINT_DELTA:
            raise ValueError("env: EnvRobot needs action_mode='joint_delta'")
        self._obs = observation
        self._sent = np.array(observation["q"], dtype=float)
        self._target = self._sent.copy()
        self._scale = np.asarray(self._u.model.qd_max_rad_s) / self._u.control_hz

    @property
    def time_s(self) -> float:
        return self._u.time_s

    @property
    def control_period_s(self) -> float:
        return self._u.control_period_s

    def read_joints(self) -> np.ndarray:
        return np.array(self._obs["q"], dtype=float)

    def command_joints(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        del qd  # a joint_delta action carries its own velocity: delta / period
        self._target = np.asarray(q, dtype=float).copy()

    def read_tool(self) -> ToolReading:
        return self._u.read_tool()

    def capture_stereo(self) -> StereoPair:
        return self._u.capture_stereo()

    def capture_left(self) -> LeftImage:
        return self._u.capture_left()

    def advance(self, dt_s: float) -> None:
        m = self._u.model
        for _ in range(max(1, round(dt_s / self._u.control_period_s))):
            a = np.clip((self._target - self._sent) / self._scale, -1.0, 1.0)
            self._sent = np.clip(self._sent + a * self._scale, m.q_min, m.q_max)
            self._obs, _, _, _, _ = self._env.step(a)
