"""Environment files: one YAML per registered environment in ``envs/``.

A file describes the site (panel, interfaces, texture), the ROV and the arm mounting, the cameras,
the drift profile, the water and the default task. It may start from another file with
``base: other_env`` and override fields (a deep merge). Files are validated when loaded; an error
names the file, the field path and what was expected.

Units are in the field names (``_m``, ``_mm``, ``_deg``, ``_s``, ``_nm``, ``_n``); poses are
``{xyz_m: [x, y, z], rpy_deg: [roll, pitch, yaw]}`` with R = Rz(yaw) Ry(pitch) Rx(roll).
"""

from __future__ import annotations

import enum
import hashlib
import json
import math
from pathlib import Path
from typing import Any

import yaml
from pydantic import Field, ValidationError, field_validator, model_validator

from ta40_task.assets import envs_dir
from ta40_task.errors import TA40Error
from ta40_task.faults import FaultsConfig
from ta40_task.fileio import read_yaml_mapping
from ta40_task.schema_base import Pose, StrictModel, Vec2, Vec3, deep_merge


class EnvConfigError(TA40Error, ValueError):
    """An environment file is missing, unreadable or invalid. The message names the file and the
    field."""


class InterfaceKindName(str, enum.Enum):
    """Receptacle kinds on the panel (see ``ta40_task.panel.interfaces``)."""

    HOT_STAB = "hot_stab"
    VALVE_CLASS4 = "valve_class4"


class InterfaceConfig(StrictModel):
    """One receptacle on the panel face."""

    name: str = Field(min_length=1, max_length=16)
    kind: InterfaceKindName
    center_m: Vec2
    breakout_torque_nm: float | None = Field(default=None, gt=0)
    running_torque_nm: float | None = Field(default=None, gt=0)

    @model_validator(mode="after")
    def _torques_only_for_valves(self) -> InterfaceConfig:
        has_torque = self.breakout_torque_nm is not None or self.running_torque_nm is not None
        if has_torque and self.kind is not InterfaceKindName.VALVE_CLASS4:
            raise ValueError("breakout_torque_nm/running_torque_nm apply to valve_class4 only")
        return self


class TextureStyleName(str, enum.Enum):
    """How a generated face is finished (``ta40_task.panel.texture.TextureStyle``)."""

    RICH = "rich"
    PLAIN = "plain"
    FOULED = "fouled"


class TextureConfig(StrictModel):
    """The panel face texture: generated from a seed, or an image file."""

    seed: int = Field(default=0, ge=0)
    px_per_mm: float = Field(default=2.0, ge=2.0, le=6.0)
    grime: float = Field(default=0.7, ge=0.0, le=1.0)
    style: TextureStyleName = TextureStyleName.RICH
    file: str | None = None


class AsBuiltConfig(StrictModel):
    """How the panel as built departs from its CAD (``ta40_task.panel.as_built``).

    The simulator renders the wear; the localiser's map is built from the CAD alone.
    """

    level: float = Field(default=0.5, ge=0.0, le=1.0)
    seed: int = Field(default=0, ge=0)


class PanelConfig(StrictModel):
    """The control panel: a vertical plate with interfaces on its face."""

    T_world_panel: Pose
    size_m: Vec2 = (1.2, 0.8)
    thickness_m: float = Field(default=0.04, gt=0.0, le=0.5)
    texture: TextureConfig = TextureConfig()
    as_built: AsBuiltConfig = AsBuiltConfig()
    interfaces: tuple[InterfaceConfig, ...] = Field(min_length=1)

    @field_validator("size_m")
    @classmethod
    def _size(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not (0.2 <= v[0] <= 5.0 and 0.2 <= v[1] <= 5.0):
            raise ValueError("expected width and height between 0.2 and 5 m")
        return v

    @model_validator(mode="after")
    def _interfaces_on_the_face(self) -> PanelConfig:
        names = [i.name for i in self.interfaces]
        if len(set(names)) != len(names):
            raise ValueError("interfaces: names must be unique")
        w, h = self.size_m
        for i in self.interfaces:
            if abs(i.center_m[0]) > w / 2 - 0.1 or abs(i.center_m[1]) > h / 2 - 0.1:
                raise ValueError(f"interfaces.{i.name}.center_m: expected at least 0.1 m inside")
        return self


class SiteConfig(StrictModel):
    """The work site."""

    seafloor_z_m: float = 0.0
    panel: PanelConfig
    damage_force_n: float = Field(default=1500.0, gt=0.0)


class RovConfig(StrictModel):
    """The vehicle and the arm's mounting on it."""

    T_world_dock: Pose
    body_size_m: Vec3 = (2.2, 1.5, 1.3)
    T_base_body: Pose = Pose(xyz_m=(-1.25, 0.0, -0.55))


class ToolSensorsConfig(StrictModel):
    """The tool's sensors as a controller reads them: the float's displacement transducers and
    a six-axis force/torque sensor between the flange and the float.

    Defaults are those of work-class parts: an LVDT read to 0.1 mm with 0.05 mm of noise, and
    a subsea strain-gauge F/T cell of a few kN range (2 N and 0.2 N m of noise, 0.5 N steps,
    a 20 ms anti-alias filter)."""

    stroke_noise_m: float = Field(default=5e-5, ge=0.0, le=0.01)
    stroke_resolution_m: float = Field(default=1e-4, ge=0.0, le=0.01)
    force_noise_n: float = Field(default=2.0, ge=0.0, le=500.0)
    torque_noise_nm: float = Field(default=0.2, ge=0.0, le=50.0)
    force_resolution_n: float = Field(default=0.5, ge=0.0, le=100.0)
    filter_time_s: float = Field(default=0.02, ge=0.0, le=1.0)


class ArmConfig(StrictModel):
    """Joint servo and encoder behaviour of the simulated hydraulic arm."""

    encoder_noise_rad: float = Field(default=1e-4, ge=0.0, le=0.01)
    encoder_resolution_rad: float = Field(default=2 * math.pi / 2**16, ge=0.0, le=0.01)
    position_gain: float = Field(default=0.3, gt=0.0, le=1.0)
    velocity_gain: float = Field(default=1.0, gt=0.0, le=2.0)
    tool_sensors: ToolSensorsConfig = ToolSensorsConfig()
    true_errors_seed: int | None = Field(default=None, ge=0)
    """Build the simulated arm from a seeded "true" set of generalized errors (1-3 mm and
    1-3 mrad per frame); None is the nominal arm. Controllers know only the nominal model or
    a calibrated one."""


class CameraIntrinsics(StrictModel):
    """Pinhole intrinsics of one camera, pixels."""

    fx: float = Field(gt=0)
    fy: float = Field(gt=0)
    cx: float = Field(gt=0)
    cy: float = Field(gt=0)
    width_px: int = Field(default=640, gt=0, le=4096)
    height_px: int = Field(default=480, gt=0, le=4096)


class CamerasConfig(StrictModel):
    """The wrist stereo rig: left camera on the flange, right camera ``baseline_m`` along its x."""

    baseline_m: float = Field(default=0.05, gt=0.0, le=0.5)
    T_flange_left: Pose
    left: CameraIntrinsics
    right: CameraIntrinsics
    near_m: float = Field(default=0.05, gt=0.0)
    far_m: float = Field(default=20.0, gt=0.0)
    survey_distance_m: float = Field(default=1.0, gt=0.2, le=3.0)
    calibrated_at: str | None = Field(default=None, min_length=1)
    """The environment (a file stem beside this file, a packaged one, or a path) at whose site
    the rig is calibrated; ``None`` is this environment's own site. A calibration session belongs
    to the rig, the arm and the water, so the environments that name the same site, with the
    same rig, arm and water, share one calibration."""

    @model_validator(mode="after")
    def _clip(self) -> CamerasConfig:
        if self.far_m <= self.near_m:
            raise ValueError("far_m: expected more than near_m")
        return self


class DriftProfileName(str, enum.Enum):
    """Base motion during an episode (see ``ta40_task.sim.drift``)."""

    NONE = "none"
    DOCKED = "docked"
    STATION_KEEPING = "station_keeping"
    SURGE = "surge"


class EnvelopeConfig(StrictModel):
    """Half-widths of the docking envelope around the nominal dock."""

    pos_mm: Vec3 = (150.0, 150.0, 150.0)
    roll_deg: float = Field(default=2.0, ge=0.0, le=30.0)
    pitch_deg: float = Field(default=2.0, ge=0.0, le=30.0)
    yaw_deg: float = Field(default=5.0, ge=0.0, le=45.0)


class DriftConfig(StrictModel):
    """Docking envelope and drift profile."""

    profile: DriftProfileName = DriftProfileName.STATION_KEEPING
    envelope: EnvelopeConfig = EnvelopeConfig()
    sigma_mm: float = Field(default=10.0, ge=0.0, le=500.0)
    sigma_deg: float = Field(default=0.3, ge=0.0, le=10.0)
    tau_s: float = Field(default=10.0, gt=0.0, le=3600.0)
    gust_rate_per_min: float = Field(default=2.0, ge=0.0)
    gust_amplitude_mm: float = Field(default=40.0, ge=0.0)
    gust_duration_s: float = Field(default=6.0, gt=0.0)


class WaterTypeName(str, enum.Enum):
    """Water types of the underwater image model (see ``ta40_task.vision.underwater``)."""

    NONE = "none"
    CLEAR_OCEANIC = "clear_oceanic"
    COASTAL_1C = "coastal_1c"
    TURBID_5C = "turbid_5c"


class WaterConfig(StrictModel):
    """Water optics for the image model."""

    type: WaterTypeName = WaterTypeName.CLEAR_OCEANIC
    turbidity: float = Field(default=1.0, ge=0.0, le=10.0)


class TaskName(str, enum.Enum):
    """The shipped task programs."""

    HOT_STAB = "hot_stab"
    VALVE_TURN = "valve_turn"


class PhysicsConfig(StrictModel):
    """Simulation settings."""

    time_step_s: float = Field(default=1.0 / 240.0, gt=0.0, le=0.02)
    # Net of buoyancy: the URDF solids' effective density is 1500 kg/m^3, sea water 1025.
    gravity_m_s2: float = Field(default=9.81 * (1.0 - 1025.0 / 1500.0), ge=0.0, le=20.0)


class EnvConfig(StrictModel):
    """One environment file."""

    id: str = Field(pattern=r"^[A-Za-z][A-Za-z0-9]*-v[0-9]+$")
    description: str = ""
    physics: PhysicsConfig = PhysicsConfig()
    site: SiteConfig
    rov: RovConfig
    arm: ArmConfig = ArmConfig()
    cameras: CamerasConfig
    drift: DriftConfig = DriftConfig()
    water: WaterConfig = WaterConfig()
    task: TaskName = TaskName.HOT_STAB
    faults: FaultsConfig = FaultsConfig()
    """Faults the simulator injects (``ta40_task.faults``); none by default."""
    source: str = Field(default="", exclude=True)
    """The file this was loaded from (not part of the file's content)."""

    def with_overrides(self, overrides: dict[str, Any]) -> EnvConfig:
        """A validated copy with some fields replaced (a deep merge of nested mappings).

        Raises:
            EnvConfigError: If the result is invalid, naming the field.
        """
        merged = deep_merge(self.model_dump(mode="json"), overrides)
        try:
            return EnvConfig.model_validate({**merged, "source": self.source})
        except ValidationError as exc:
            raise EnvConfigError(f"{self.source}: {_describe(exc.errors()[0])}") from None

    def config_hash(self) -> str:
        """A short hash of the configuration content, for campaign records."""
        content = self.model_dump(mode="json")
        if not self.faults.any_configured:  # hashes of files without faults stay as they were
            del content["faults"]
        if content["cameras"]["calibrated_at"] is None:  # likewise before calibration sites
            del content["cameras"]["calibrated_at"]
        texture = content["site"]["panel"]["texture"]
        if texture["style"] == TextureStyleName.RICH.value:  # likewise before texture styles
            del texture["style"]
        text = json.dumps(content, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def available_envs() -> list[str]:
    """Names (file stems) of the packaged environment files."""
    return sorted(p.stem for p in envs_dir().glob("*.yaml"))


def resolve_env_path(env: str | Path) -> Path:
    """Find an environment file: a path, a packaged file stem, or a registered id."""
    path = Path(env)
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise EnvConfigError(f"{path}: environment file not found")
        return path
    candidate = envs_dir() / f"{env}.yaml"
    if candidate.is_file():
        return candidate
    bare = str(env).removeprefix("ta40_task/")
    for p in sorted(envs_dir().glob("*.yaml")):
        try:
            raw = yaml.safe_load(p.read_text())
        except (yaml.YAMLError, UnicodeDecodeError):
            continue
        if isinstance(raw, dict) and raw.get("id") == bare:
            return p
    raise EnvConfigError(
        f"--env {env}: no such environment; expected a YAML path or one of {available_envs()}"
    )


def _read_raw(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    if path.resolve() in seen:
        raise EnvConfigError(f"{path}: base: circular reference")
    raw = read_yaml_mapping(path, EnvConfigError)
    base = raw.pop("base", None)
    if base is None:
        return raw
    return deep_merge(_read_raw(related_env_path(str(base), path), (*seen, path.resolve())), raw)


def related_env_path(name: str, source: Path) -> Path:
    """An environment that a file names (its ``base``, its ``cameras.calibrated_at``): a file
    stem beside ``source`` first, then what ``resolve_env_path`` finds.

    Raises:
        EnvConfigError: If there is no such environment.
    """
    sibling = Path(source).parent / f"{name}.yaml"
    return sibling if sibling.is_file() else resolve_env_path(name)


def _describe(err: dict) -> str:
    loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
    kind = err["type"]
    if kind == "extra_forbidden":
        return f"{loc}: unknown field"
    if kind == "missing":
        return f"{loc}: missing field"
    msg = err["msg"].removeprefix("Value error, ")
    return f"{loc}: {msg}"


def load_env(env: str | Path) -> EnvConfig:
    """Load and validate an environment file.

    Args:
        env: A YAML path, the stem of a packaged file (``subsea_panel``), or its id
            (``SubseaPanel-v0``, optionally prefixed ``ta40_task/``).

    Returns:
        The validated, frozen configuration.

    Raises:
        EnvConfigError: Naming the file, the field and what was expected.
    """
    path = resolve_env_path(env)
    raw = _read_raw(path)
    try:
        cfg = EnvConfig.model_validate({**raw, "source": str(path)})
    except ValidationError as exc:
        raise EnvConfigError(f"{path}: {_describe(exc.errors()[0])}") from None
    tex = cfg.site.panel.texture
    if tex.file is not None:
        tex_path = (path.parent / tex.file).resolve()
        if not tex_path.is_file():
            raise EnvConfigError(f"{path}: site.panel.texture.file: {tex.file} does not exist")
    if cfg.cameras.calibrated_at is not None:
        try:
            related_env_path(cfg.cameras.calibrated_at, path)
        except EnvConfigError:
            raise EnvConfigError(
                f"{path}: cameras.calibrated_at: no environment {cfg.cameras.calibrated_at!r}; "
                f"expected a file stem beside it or one of {available_envs()}"
            ) from None
    return cfg
