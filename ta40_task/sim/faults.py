"""Injected faults: the episode's drawn fault schedule and what each fault does to the world.

``FaultSchedule`` is built once per episode from the environment's ``faults:`` section
(``ta40_task.faults``) and one generator of the world. It draws every fault's window and its
seeded details at construction, then ``SubseaWorld`` asks it, at the right places, what the
faults change:

- ``process_image``: the delivered image of a camera (occlusion, frozen frame, blackout);
- ``water_model`` and ``image_gain``: the lamps (lamp failure);
- ``gust_offsets``: extra base motion (gusts);
- ``servo_scale`` and ``servo_change_times_s``: the joint servos' speed and acceleration limits
  (servo degradation);
- ``encoder_reading``: the encoders (encoder glitch);
- ``T_left_knocked``: the camera mount on the flange (mount shift).

Each fault kind draws from its own generator, spawned from the one given in ``FaultKind`` order
whether the fault is configured or not, so adding or removing one fault never changes what
another one draws. Nothing outside ``ta40_task.sim`` sees this module; ``true_log`` is for the
episode record (scoring) only.

Times are simulation seconds from the start of the episode; a fault is on for
``start_s <= t < end_s``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ta40_task.faults import (
    CameraBlackoutFault,
    EncoderGlitchFault,
    FaultKind,
    FaultsConfig,
    FaultWindow,
    FrozenFrameFault,
    GlitchMode,
    GustsFault,
    LampFailureFault,
    LampSide,
    MountShiftFault,
    OcclusionFault,
    ServoDegradationFault,
)
from ta40_task.sim.cameras import CameraImage
from ta40_task.vision.underwater import WaterModel

GUST_HORIZON_S = 3600.0
"""Gusts of a window without an end are drawn for this long after its start."""

OCCLUSION_SOFT_EDGE = 0.35
"""Fraction of the blob's radius over which its opacity fades to zero at the rim."""

_CAMERAS = ("left", "right")


@dataclasses.dataclass(frozen=True)
class _Window:
    start_s: float
    end_s: float

    def on(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.end_s


@dataclasses.dataclass(frozen=True)
class _Blob:
    """A drawn occlusion: ellipse semi-axes (px), orientation, path, colour, texture."""

    semi_axes_px: tuple[float, float]
    angle_rad: float
    p0_px: tuple[float, float]
    p1_px: tuple[float, float]
    rgb: tuple[float, float, float]
    waves: np.ndarray  # (3, 3): (kx, ky, phase) of three lumps in the blob's unit frame


def _unit_vector(rng: np.random.Generator) -> np.ndarray:
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


def _rotation(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """Rodrigues: rotation matrix (3, 3) of ``angle_rad`` about the unit ``axis``."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle_rad) * K + (1.0 - math.cos(angle_rad)) * (K @ K)


class FaultSchedule:
    """The faults of one episode, drawn from its seed, and their effects.

    Args:
        faults: The environment's ``faults:`` section.
        rng: The world's fault generator; one child per ``FaultKind`` is spawned from it.
        image_size_px: Width and height of the camera images, pixels (for the occlusion path).

    With no fault configured every query is a cheap no-op (``any`` is False).
    """

    def __init__(
        self, faults: FaultsConfig, rng: np.random.Generator, image_size_px: tuple[int, int]
    ) -> None:
        streams = dict(zip(FaultKind, rng.spawn(len(FaultKind)), strict=True))
        self._faults: dict[FaultKind, FaultWindow] = dict(faults.configured())
        self._windows: dict[FaultKind, _Window] = {}
        self._drawn: dict[FaultKind, dict] = {}
        for kind, fault in self._faults.items():
            g = streams[kind]
            self._windows[kind] = _Window(*fault.draw_window(g))
            self._draw_details(kind, fault, g, image_size_px)
        self.any = bool(self._faults)
        """Whether any fault is configured."""
        self.affects_images = any(
            k in self._faults
            for k in (
                FaultKind.CAMERA_BLACKOUT,
                FaultKind.FROZEN_FRAME,
                FaultKind.OCCLUSION,
                FaultKind.LAMP_FAILURE,
            )
        )
        """Whether captures need ``process_image``, ``water_model`` and ``image_gain``."""
        self.has_gusts = FaultKind.GUSTS in self._faults
        self.has_servo_fault = FaultKind.SERVO_DEGRADATION in self._faults
        self.has_encoder_fault = FaultKind.ENCODER_GLITCH in self._faults
        self.has_mount_shift = FaultKind.MOUNT_SHIFT in self._faults
        self._last_frame: dict[str, CameraImage | None] = dict.fromkeys(_CAMERAS)
        self._held_frame: dict[str, CameraImage | None] = dict.fromkeys(_CAMERAS)
        self._last_q: np.ndarray | None = None
        self._held_q: float | None = None

    # --- drawing ----------------------------------------------------------------------------

    def _draw_details(
        self,
        kind: FaultKind,
        fault: FaultWindow,
        g: np.random.Generator,
        image_size_px: tuple[int, int],
    ) -> None:
        w = self._windows[kind]
        if kind is FaultKind.OCCLUSION:
            assert isinstance(fault, OcclusionFault)
            self._blob = self._draw_blob(fault, g, image_size_px)
            b = self._blob
            self._drawn[kind] = {
                "semi_axes_px": list(b.semi_axes_px),
                "angle_rad": b.angle_rad,
                "from_px": list(b.p0_px),
                "to_px": list(b.p1_px),
                "rgb": list(b.rgb),
            }
        elif kind is FaultKind.GUSTS:
            assert isinstance(fault, GustsFault)
            end = min(w.end_s, w.start_s + GUST_HORIZON_S)
            n = int(g.poisson(fault.rate_per_min / 60.0 * (end - w.start_s)))
            starts = np.sort(g.uniform(w.start_s, end, n))
            direction = g.uniform(0.0, 2.0 * math.pi, n)
            yaw_peak = g.uniform(-1.0, 1.0, n) * math.radians(fault.yaw_deg)
            self._gusts = np.column_stack([starts, direction, yaw_peak])  # (n, 3)
            self._gust_amp_m = fault.amplitude_mm * 1e-3
            self._gust_dur_s = fault.gust_duration_s
            self._drawn[kind] = {
                "gusts": [
                    {"t0_s": float(t0), "direction_rad": float(d), "yaw_peak_rad": float(y)}
                    for t0, d, y in self._gusts
                ]
            }
        elif kind is FaultKind.MOUNT_SHIFT:
            assert isinstance(fault, MountShiftFault)
            shift_dir = _unit_vector(g)
            axis = _unit_vector(g)
            T = np.eye(4)
            T[:3, :3] = _rotation(axis, math.radians(fault.rotation_deg))
            T[:3, 3] = fault.shift_mm * 1e-3 * shift_dir
            self._T_left_knocked = T
            self._drawn[kind] = {
                "shift_direction": shift_dir.tolist(),
                "rotation_axis": axis.tolist(),
                "T_left_knocked": T.tolist(),
            }

    @staticmethod
    def _draw_blob(
        fault: OcclusionFault, g: np.random.Generator, image_size_px: tuple[int, int]
    ) -> _Blob:
        width, height = image_size_px
        aspect = float(g.uniform(0.55, 1.0))
        a = math.sqrt(fault.coverage * width * height / (math.pi * aspect))
        angle = float(g.uniform(0.0, math.pi))
        heading = float(g.uniform(0.0, 2.0 * math.pi))
        u = np.array([math.cos(heading), math.sin(heading)])
        centre = np.array([width / 2, height / 2]) + g.uniform(-0.15, 0.15, 2) * (width, height)
        # From the image border behind the centre to the one ahead (half the blob in view there).
        with np.errstate(divide="ignore"):
            reach = np.where(np.abs(u) > 1e-9, (np.array([width, height]) / 2) / np.abs(u), np.inf)
        half_path = float(reach.min())
        grey = float(g.uniform(70.0, 140.0))
        brown = float(g.uniform(0.0, 1.0))
        rgb = (grey * (1 + 0.3 * brown), grey * (1 + 0.08 * brown), grey * (1 - 0.3 * brown))
        kx = g.uniform(1.5, 4.0, 3) * g.choice([-1.0, 1.0], 3)
        waves = np.column_stack([kx, g.uniform(1.5, 4.0, 3), g.uniform(0.0, 2 * math.pi, 3)])
        return _Blob(
            semi_axes_px=(a, a * aspect),
            angle_rad=angle,
            p0_px=tuple((centre - half_path * u).tolist()),
            p1_px=tuple((centre + half_path * u).tolist()),
            rgb=tuple(min(255.0, c) for c in rgb),
            waves=waves,
        )

    # --- queries ----------------------------------------------------------------------------

    def on(self, kind: FaultKind, t_s: float) -> bool:
        """Whether fault ``kind`` is configured and on at ``t_s``."""
        w = self._windows.get(kind)
        return w is not None and w.on(t_s)

    def true_log(self) -> list[dict]:
        """The drawn schedule, JSON-ready, for scoring only.

        Returns:
            One dict per configured fault, in ``FaultKind`` order: ``kind``, ``start_s``,
            ``end_s`` (``None``: to the end of the episode), the fault's parameters, and what was
            drawn for it (the occlusion's blob and path, the gusts, the mount's knock).
        """
        out = []
        for kind, fault in self._faults.items():
            w = self._windows[kind]
            params = fault.model_dump(mode="json", exclude={"start_s", "duration_s"})
            out.append({
                "kind": kind.value, "start_s": w.start_s,
                "end_s": None if math.isinf(w.end_s) else w.end_s,
                **params, **self._drawn.get(kind, {}),
            })  # fmt: skip
        return out

    # --- images -----------------------------------------------------------------------------

    def water_model(self, base: WaterModel, t_s: float) -> WaterModel:
        """The water model with the lamps a lamp failure leaves, at ``t_s``."""
        if not self.on(FaultKind.LAMP_FAILURE, t_s):
            return base
        fault = self._faults[FaultKind.LAMP_FAILURE]
        assert isinstance(fault, LampFailureFault)
        lamps = tuple(
            dataclasses.replace(lamp, power=lamp.power * fault.power_factor)
            if self._lamp_fails(lamp.position_m[0], fault.side)
            else lamp
            for lamp in base.lamps
        )
        return dataclasses.replace(base, lamps=lamps)

    @staticmethod
    def _lamp_fails(x_m: float, side: LampSide) -> bool:
        return x_m < 0.0 if side is LampSide.PORT else x_m > 0.0

    def image_gain(self, base: WaterModel, t_s: float) -> float:
        """Brightness left by a lamp failure when no water model shapes the light: the failed
        lamps' share of the total lamp power is lost evenly over the image (1.0: no change)."""
        if not self.on(FaultKind.LAMP_FAILURE, t_s):
            return 1.0
        total = sum(lamp.power for lamp in base.lamps)
        if total <= 0.0:
            return 1.0
        return sum(lamp.power for lamp in self.water_model(base, t_s).lamps) / total

    def process_image(
        self, camera: str, image: CameraImage, t_s: float, disparity_px: float
    ) -> CameraImage:
        """What a camera delivers at ``t_s``, from what it would see without camera faults.

        In order: the occlusion's blob is composited over the view (it is in the water); a
        frozen camera then sends the last frame it sent before its window instead (the first
        frame of the window if there was none); a blacked-out camera sends zeros.

        Args:
            camera: ``"left"`` or ``"right"``.
            image: The rendered (and water-degraded) view; not modified.
            t_s: Simulation time of the capture, seconds.
            disparity_px: Stereo disparity of the occluding blob in this camera, pixels (0 for
                the left camera; the right one sees the blob shifted by it to the left).

        Returns:
            The delivered image; depth and segmentation stay the render's (simulator truth).
        """
        rgb = image.rgb
        if self._occludes(camera, t_s):
            rgb = self._composite_blob(rgb, t_s, disparity_px)
        live = CameraImage(rgb, image.depth_m, image.segmentation)
        frozen = self._faults.get(FaultKind.FROZEN_FRAME)
        if isinstance(frozen, FrozenFrameFault) and frozen.cameras.affects(camera):
            if self.on(FaultKind.FROZEN_FRAME, t_s):
                if self._held_frame[camera] is None:
                    self._held_frame[camera] = self._last_frame[camera] or live
                held = self._held_frame[camera]
                rgb = held.rgb.copy()
            else:
                self._held_frame[camera] = None
                self._last_frame[camera] = live
        blackout = self._faults.get(FaultKind.CAMERA_BLACKOUT)
        if (
            isinstance(blackout, CameraBlackoutFault)
            and blackout.cameras.affects(camera)
            and self.on(FaultKind.CAMERA_BLACKOUT, t_s)
        ):
            rgb = np.zeros_like(rgb)
        if rgb is image.rgb:
            return image
        return CameraImage(rgb, image.depth_m, image.segmentation)

    def _occludes(self, camera: str, t_s: float) -> bool:
        fault = self._faults.get(FaultKind.OCCLUSION)
        return (
            isinstance(fault, OcclusionFault)
            and fault.cameras.affects(camera)
            and self.on(FaultKind.OCCLUSION, t_s)
        )

    def occlusion_alpha(self, shape_hw: tuple[int, int], t_s: float, disparity_px: float = 0.0):
        """The blob's opacity over an image at ``t_s``: shape (H, W), float32 in [0, 1]
        (zeros outside the occlusion's window)."""
        h, w = shape_hw
        alpha = np.zeros((h, w), np.float32)
        if not self.on(FaultKind.OCCLUSION, t_s):
            return alpha
        fault = self._faults[FaultKind.OCCLUSION]
        assert isinstance(fault, OcclusionFault)
        b = self._blob
        win = self._windows[FaultKind.OCCLUSION]
        s = (t_s - win.start_s) / (win.end_s - win.start_s)
        cx = b.p0_px[0] + s * (b.p1_px[0] - b.p0_px[0]) - disparity_px
        cy = b.p0_px[1] + s * (b.p1_px[1] - b.p0_px[1])
        r = max(b.semi_axes_px)
        x0, x1 = max(0, int(cx - r)), min(w, int(cx + r) + 1)
        y0, y1 = max(0, int(cy - r)), min(h, int(cy + r) + 1)
        if x0 >= x1 or y0 >= y1:
            return alpha
        xs = np.arange(x0, x1, dtype=np.float32) - np.float32(cx)
        ys = np.arange(y0, y1, dtype=np.float32)[:, None] - np.float32(cy)
        c, sn = math.cos(b.angle_rad), math.sin(b.angle_rad)
        u = (c * xs + sn * ys) / np.float32(b.semi_axes_px[0])  # blob's unit frame
        v = (-sn * xs + c * ys) / np.float32(b.semi_axes_px[1])
        rho = np.sqrt(u * u + v * v)
        edge = np.clip((1.0 - rho) / OCCLUSION_SOFT_EDGE, 0.0, 1.0)
        edge = edge * edge * (3.0 - 2.0 * edge)  # smoothstep
        lumps = np.zeros_like(rho)
        for kx, ky, phase in b.waves:
            lumps += np.cos(kx * u + ky * v + phase)
        alpha[y0:y1, x0:x1] = fault.opacity * edge * (0.8 + 0.08 * lumps)
        return np.clip(alpha, 0.0, 1.0, out=alpha)

    def _composite_blob(self, rgb: np.ndarray, t_s: float, disparity_px: float) -> np.ndarray:
        alpha = self.occlusion_alpha(rgb.shape[:2], t_s, disparity_px)[..., None]
        colour = np.array(self._blob.rgb, np.float32)
        out = rgb.astype(np.float32) * (1.0 - alpha) + colour * alpha
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)

    # --- the base ---------------------------------------------------------------------------

    def gust_offsets(self, t_s: np.ndarray) -> np.ndarray | None:
        """The gusts' offsets of the base in the docked frame at increasing times ``t_s``.

        Args:
            t_s: Times, shape (n,), seconds, increasing.

        Returns:
            Offsets ``(x, y, z, roll, pitch, yaw)``, shape (n, 6), metres and radians, or
            ``None`` when no gust acts at any of the times.
        """
        if not self.has_gusts or t_s.shape[0] == 0:
            return None
        g = self._gusts
        dur = self._gust_dur_s
        lo, hi = np.searchsorted(g[:, 0], (t_s[0] - dur, t_s[-1]), side="right")
        if lo == hi:
            return None
        out = np.zeros((t_s.shape[0], 6))
        for start, direction, yaw_peak in g[lo:hi]:
            a, b = np.searchsorted(t_s, (start, start + dur))
            if a == b:
                continue
            shape = 0.5 * (1.0 - np.cos((2.0 * math.pi / dur) * (t_s[a:b] - start)))
            out[a:b, 0] += self._gust_amp_m * math.cos(direction) * shape
            out[a:b, 1] += self._gust_amp_m * math.sin(direction) * shape
            out[a:b, 5] += yaw_peak * shape
        return out

    # --- servos and encoders ----------------------------------------------------------------

    def servo_change_times_s(self) -> tuple[float, ...]:
        """Times at which the servo limits change, seconds, increasing (empty: never)."""
        if not self.has_servo_fault:
            return ()
        w = self._windows[FaultKind.SERVO_DEGRADATION]
        return tuple(t for t in (w.start_s, w.end_s) if math.isfinite(t))

    def servo_scale(self, t_s: float) -> np.ndarray:
        """Factor on each joint's servo speed and acceleration limits at ``t_s``, shape (6,)."""
        scale = np.ones(6)
        if self.on(FaultKind.SERVO_DEGRADATION, t_s):
            fault = self._faults[FaultKind.SERVO_DEGRADATION]
            assert isinstance(fault, ServoDegradationFault)
            scale[fault.joint - 1] = fault.gain_factor
        return scale

    def encoder_reading(self, q: np.ndarray, t_s: float) -> np.ndarray:
        """What the encoders report at ``t_s``, from the healthy readings ``q`` (6,), radians."""
        fault = self._faults.get(FaultKind.ENCODER_GLITCH)
        if not isinstance(fault, EncoderGlitchFault):
            return q
        j = fault.joint - 1
        if not self.on(FaultKind.ENCODER_GLITCH, t_s):
            self._held_q = None
            self._last_q = q
            return q
        q = q.copy()
        if fault.mode is GlitchMode.JUMP:
            q[j] += fault.jump_rad
        else:
            if self._held_q is None:
                self._held_q = float((q if self._last_q is None else self._last_q)[j])
            q[j] = self._held_q
        return q

    # --- the camera mount -------------------------------------------------------------------

    def T_left_knocked(self, t_s: float) -> np.ndarray | None:
        """Pose of the knocked left camera in the left camera's nominal mounting frame at
        ``t_s``, (4, 4), metres; ``None`` before the knock (or without a mount shift)."""
        if not self.on(FaultKind.MOUNT_SHIFT, t_s):
            return None
        return self._T_left_knocked.copy()
