"""Underwater image formation: degrade a clean render using its depth buffer.

The model is the revised underwater image formation model of Akkaynak & Treibitz (CVPR 2018,
"A Revised Underwater Image Formation Model"), lit by lamps on the vehicle instead of daylight.
Per colour channel ``k`` and pixel, with ``r`` the range along the pixel's ray:

    direct      D_k = J_k * E_k(X) * exp(-c_k * r)
    illuminance E_k(X) = ambient_k + sum_l P_l * beam_l(X) / r_l^2 * exp(-c_k * r_l)
    backscatter B_k = Binf_k * ambient_k * (1 - exp(-c_k r))
                    + Binf_k * V * c_k / (c_k + kappa) * (1 - exp(-(c_k + kappa) r))

``J`` is the render read as albedo, ``X`` the pixel's 3-D point, ``r_l`` its distance to lamp
``l``. The lamp-lit veil uses a lamp-light map ``V`` (lamp irradiance 1 m along each ray) and an
extra decay ``kappa`` because lamp light falls off away from the vehicle, unlike daylight. Then, in
this order: forward-scatter blur growing with range, marine snow, sensor noise, 8-bit
quantisation. Arithmetic is linear in the 8-bit values: the render is not sRGB-decoded, so
``WaterType.NONE`` can return it bit for bit.

Frames: the camera frame is OpenCV's (x right, y down, z forward), metres.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
from types import MappingProxyType

import cv2
import numpy as np
from scipy.special import ndtri

from ta40_task.errors import TA40Error


class WaterModelError(TA40Error, ValueError):
    """A water-model field or a ``degrade`` argument is missing, mis-shaped or out of range."""


OPEN_WATER_DEPTH_M = 100.0
"""Depth-buffer values at or beyond this (and +inf) are open water: no geometry on the ray."""
_OPEN_WATER_RANGE_M = 1.0e4
"""Largest depth the arithmetic uses, for water too thin for ``_MAX_OPTICAL_DEPTH`` to cap it."""
LAMP_VEIL_DECAY_PER_M = 1.0
"""``kappa``: how fast the lamp-lit part of the veil stops growing with range (lamp falloff)."""
_MAX_OPTICAL_DEPTH = 40.0
"""Optical depth at which depths are capped (exp(-40) ~ 4e-18), before the slow path of exp()."""
_MAX_VEIL_DECAY = 25.0
"""Cap on ``kappa * r`` in the lamp-veil term, likewise (exp(-25) ~ 1e-11)."""
_N_SCRATCH = 16
"""Full-frame float32 planes ``degrade`` works in."""
_MIN_LAMP_DISTANCE_M = 0.01
"""Floor on lamp-to-point distance, so a point at a lamp stays finite."""
BLUR_LEVEL_RANGES_M = (1.0, 3.0)
"""Ranges of the pre-blurred copies that the forward-scatter blur blends between."""
_MIN_BLUR_SIGMA_PX = 0.25
"""Gaussian sigmas below this change nothing visible; such copies are skipped."""
SNOW_NEAR_M = 0.05
"""Marine snow is not drawn closer than this to the camera (it would fill the frame)."""
SNOW_DIAMETER_M = (0.5e-3, 5.0e-3)
"""Marine-snow floc diameters, log-uniform; marine snow is by definition larger than 0.5 mm."""
SNOW_ALBEDO = 0.6
"""Fraction of the lamp light a floc sends back towards the camera."""
SNOW_SOFTNESS_PX = 0.7
"""Gaussian sigma, pixels, that softens each floc's disc (optics and pixel footprint)."""
SNOW_MIN_PEAK_DN = 0.5
"""Flocs whose peak would add less than this are not drawn (they would not change the image)."""


@dataclasses.dataclass(frozen=True)
class WaterOptics:
    """Optical constants of one water type, per channel (R, G, B).

    Attributes:
        attenuation_per_m: Beam attenuation coefficient ``c = a + b``, 1/m, at turbidity 1.
        backscatter_rgb: ``Binf``: veiling radiance of infinitely deep water under unit white
            irradiance, as a fraction of a white Lambertian target's radiance under the same
            irradiance; also the colour of the residual daylight at depth.
        forward_scatter: Multiplier of ``WaterModel.blur_px`` (more particles, more blur).
    """

    attenuation_per_m: tuple[float, float, float]
    backscatter_rgb: tuple[float, float, float]
    forward_scatter: float

    @property
    def ambient_rgb(self) -> tuple[float, float, float]:
        """Colour of the residual daylight, the veil colour scaled to a maximum of 1."""
        peak = max(self.backscatter_rgb)
        if peak <= 0.0:
            return (1.0, 1.0, 1.0)
        r, g, b = (v / peak for v in self.backscatter_rgb)
        return (r, g, b)


class WaterType(enum.Enum):
    """Water body, after Jerlov's classification (oceanic I-III, coastal 1C-9C)."""

    NONE = "none"
    """No water: ``degrade`` returns the render unchanged."""
    CLEAR_OCEANIC = "clear_oceanic"
    """Jerlov oceanic type I/II: blue, red lost within a few metres."""
    COASTAL_1C = "coastal_1c"
    """Jerlov coastal type 1C: green-blue, a few times more attenuating."""
    TURBID_5C = "turbid_5c"
    """Jerlov coastal type 5C: green-brown, c of 1-1.6 /m, visibility of a few metres."""

    @property
    def optics(self) -> WaterOptics:
        """The water type's optical constants."""
        return _OPTICS[self]


# Approximate values (think +-30%), (R, G, B). Each Jerlov type is defined by its diffuse
# attenuation Kd (Jerlov 1976, "Marine Optics", Table XXVII); averaged over camera bands R ~600-650,
# G ~525-550, B ~450-475 nm it is I/II (0.32, 0.07, 0.04), 1C (0.37, 0.13, 0.21), 5C (0.47, 0.31,
# 0.50) /m. The beam attenuation c = a + b used here is larger by an assumed scattering b of about
# 0.05 (I/II), 0.3 (1C) and 1 /m (5C), the order of the Jerlov-type IOPs of Solonenko & Mobley
# (2015, Appl. Opt. 54(17):5392), from which Akkaynak & Treibitz (CVPR 2017, 2018) derive their
# per-channel coefficients. Binf and forward_scatter are hand-tuned for plausible colour only.
_OPTICS = MappingProxyType(
    {
        WaterType.NONE: WaterOptics((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0),
        WaterType.CLEAR_OCEANIC: WaterOptics((0.37, 0.10, 0.08), (0.05, 0.45, 0.75), 1.0),
        WaterType.COASTAL_1C: WaterOptics((0.70, 0.45, 0.55), (0.12, 0.50, 0.35), 1.5),
        WaterType.TURBID_5C: WaterOptics((1.50, 1.15, 1.55), (0.30, 0.60, 0.30), 2.5),
    }
)


def _finite(name: str, value: object) -> float:
    if isinstance(value, bool):
        raise WaterModelError(f"{name}: expected a real number, got {value!r}")
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise WaterModelError(f"{name}: expected a real number, got {value!r}") from exc
    if not math.isfinite(out):
        raise WaterModelError(f"{name}: expected a finite number, got {out}")
    return out


def _non_negative(name: str, value: object) -> float:
    out = _finite(name, value)
    if out < 0.0:
        raise WaterModelError(f"{name}: expected >= 0, got {out}")
    return out


def _vector3(name: str, value: object) -> tuple[float, float, float]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise WaterModelError(f"{name}: expected 3 numbers, got {value!r}") from exc
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise WaterModelError(f"{name}: expected 3 finite numbers, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclasses.dataclass(frozen=True)
class Lamp:
    """A lamp on the vehicle, fixed in the camera frame.

    The beam is ``max(cos(theta), 0) ** m`` of the angle ``theta`` off the lamp axis, with ``m``
    such that the intensity halves at ``beam_half_angle_deg`` (90 deg: a nearly even hemisphere).

    Attributes:
        position_m: Lamp position in the camera frame (x right, y down, z forward), shape (3,),
            metres.
        power: Irradiance the lamp gives 1 m away on its axis, in the absence of water, relative
            (1.0 with the default exposure lights a white target to about 3/8 of full scale).
        beam_half_angle_deg: Half-power half-angle of the beam, degrees, in (0, 90].
        direction: Beam axis in the camera frame, shape (3,); normalised on construction.
    """

    position_m: tuple[float, float, float]
    power: float = 1.0
    beam_half_angle_deg: float = 50.0
    direction: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_m", _vector3("Lamp.position_m", self.position_m))
        object.__setattr__(self, "power", _non_negative("Lamp.power", self.power))
        half = _finite("Lamp.beam_half_angle_deg", self.beam_half_angle_deg)
        if not 0.0 < half <= 90.0:
            raise WaterModelError(f"Lamp.beam_half_angle_deg: expected in (0, 90], got {half}")
        object.__setattr__(self, "beam_half_angle_deg", half)
        d = np.array(_vector3("Lamp.direction", self.direction))
        norm = float(np.linalg.norm(d))
        if norm < 1e-9:
            raise WaterModelError(f"Lamp.direction: expected a non-zero vector, got {d.tolist()}")
        dx, dy, dz = (float(v) for v in d / norm)
        object.__setattr__(self, "direction", (dx, dy, dz))

    @property
    def beam_exponent(self) -> float:
        """``m`` of the ``cos(theta) ** m`` beam, > 0."""
        # cos(90 deg) rounds to 6e-17, which gives the intended tiny positive exponent.
        return math.log(0.5) / math.log(math.cos(math.radians(self.beam_half_angle_deg)))


DEFAULT_LAMPS = (Lamp((-0.25, -0.1, 0.0)), Lamp((0.25, -0.1, 0.0)))
"""Two flood lamps 0.25 m either side of the camera and 0.1 m above it, looking forward."""


@dataclasses.dataclass(frozen=True)
class WaterModel:
    """Water, lighting and sensor parameters of the underwater image formation model.

    Attributes:
        water: Water type; ``WaterType.NONE`` makes ``degrade`` return the render unchanged.
        turbidity: Multiplier of the water type's attenuation ``c`` (so of the backscatter
            build-up and of the forward-scatter blur), >= 0; 1 is the nominal water type.
        lamps: The vehicle's lamps; empty for ambient light only.
        ambient: Residual daylight irradiance, relative to a lamp's ``power`` (its colour is the
            water's), >= 0.
        exposure: Camera gain: 8-bit value = 255 * exposure * radiance, where a white target
            under unit irradiance has radiance 1, > 0. The default puts a white panel 1 m ahead
            in clear oceanic water with the default lamps at about 190 of 255.
        noise_sigma: Standard deviation of the Gaussian read noise, 8-bit units (DN), >= 0.
        shot_noise_factor: Shot-noise variance per DN of signal (the conversion gain in DN per
            photo-electron), DN, >= 0.
        blur_px: Forward-scatter blur: Gaussian sigma at 1 m range in nominal water, pixels,
            >= 0; it grows in proportion to range and turbidity.
        marine_snow_per_m3: Mean number of marine-snow flocs per cubic metre, >= 0.
        snow_max_range_m: Flocs are drawn between ``SNOW_NEAR_M`` and this range, metres,
            > ``SNOW_NEAR_M``.
    """

    water: WaterType
    turbidity: float = 1.0
    lamps: tuple[Lamp, ...] = DEFAULT_LAMPS
    ambient: float = 0.02
    exposure: float = 0.5
    noise_sigma: float = 2.0
    shot_noise_factor: float = 0.05
    blur_px: float = 0.5
    marine_snow_per_m3: float = 30.0
    snow_max_range_m: float = 2.5

    def __post_init__(self) -> None:
        if not isinstance(self.water, WaterType):
            raise WaterModelError(f"water: expected a WaterType, got {self.water!r}")
        try:
            lamps = tuple(self.lamps)
        except TypeError as exc:
            raise WaterModelError(f"lamps: expected a tuple of Lamp, got {self.lamps!r}") from exc
        for i, lamp in enumerate(lamps):
            if not isinstance(lamp, Lamp):
                raise WaterModelError(f"lamps[{i}]: expected a Lamp, got {lamp!r}")
        object.__setattr__(self, "lamps", lamps)
        for name in (
            "turbidity",
            "ambient",
            "noise_sigma",
            "shot_noise_factor",
            "blur_px",
            "marine_snow_per_m3",
        ):
            object.__setattr__(self, name, _non_negative(name, getattr(self, name)))
        exposure = _finite("exposure", self.exposure)
        if exposure <= 0.0:
            raise WaterModelError(f"exposure: expected > 0, got {exposure}")
        object.__setattr__(self, "exposure", exposure)
        snow_range = _finite("snow_max_range_m", self.snow_max_range_m)
        if snow_range <= SNOW_NEAR_M:
            raise WaterModelError(
                f"snow_max_range_m: expected > {SNOW_NEAR_M} (SNOW_NEAR_M), got {snow_range}"
            )
        object.__setattr__(self, "snow_max_range_m", snow_range)

    @property
    def attenuation_per_m(self) -> np.ndarray:
        """Effective beam attenuation ``c * turbidity``, shape (3,) (R, G, B), float64, 1/m."""
        return np.array(self.water.optics.attenuation_per_m) * self.turbidity


# ---------------------------------------------------------------------------------------------
# Per-image-size geometry, cached.


@dataclasses.dataclass(frozen=True, eq=False)
class _LampRays:
    """One lamp against every pixel ray ``p = (x, y, 1)`` (the point at depth z is ``z p``)."""

    two_p_dot_l: np.ndarray  # (H, W) float32, 2 p . l, m
    p_dot_d: np.ndarray  # (H, W) float32, p . d
    l_dot_l: float  # |l|^2, m^2
    l_dot_d: float  # l . d, m
    power: float
    exponent: float
    cos_never_negative: bool  # every point in front of the camera is in front of the lamp


@dataclasses.dataclass(frozen=True, eq=False)
class _RayGeometry:
    ray_len: np.ndarray  # (H, W) float32, |p|: range per metre of depth
    ray_len2: np.ndarray  # (H, W) float32, |p|^2
    veil: np.ndarray  # (H, W) float32, lamp irradiance 1 m along the ray (no water), relative
    lamps: tuple[_LampRays, ...]


def _readonly(a: np.ndarray) -> np.ndarray:
    out = np.ascontiguousarray(a, dtype=np.float32)
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=4)  # a stereo pair needs 2; each entry is ~7 planes of float32
def _geometry(h: int, w: int, k_bytes: bytes, lamps: tuple[Lamp, ...]) -> _RayGeometry:
    K = np.frombuffer(k_bytes, dtype=np.float64).reshape(3, 3)
    Kinv = np.linalg.inv(K)
    u = np.arange(w, dtype=np.float64)[None, :]
    v = np.arange(h, dtype=np.float64)[:, None]
    # K is upper triangular with last row (0, 0, 1), so K^-1 [u, v, 1] has z = 1.
    x = Kinv[0, 0] * u + Kinv[0, 1] * v + Kinv[0, 2]
    y = np.broadcast_to(Kinv[1, 1] * v + Kinv[1, 2], (h, w))
    ray_len2 = x * x + y * y + 1.0
    ray_len = np.sqrt(ray_len2)
    veil = np.zeros((h, w))
    lamp_rays = []
    for lamp in lamps:
        lx, ly, lz = lamp.position_m
        dx, dy, dz = lamp.direction
        m = lamp.beam_exponent
        # Lamp light on the water 1 m along the ray, which the lamp-lit veil scales with.
        qx, qy, qz = x / ray_len - lx, y / ray_len - ly, 1.0 / ray_len - lz
        q2 = np.maximum(qx * qx + qy * qy + qz * qz, _MIN_LAMP_DISTANCE_M**2)
        cos = np.maximum((qx * dx + qy * dy + qz * dz) / np.sqrt(q2), 0.0)
        veil += lamp.power * cos**m / q2
        p_dot_d = x * dx + y * dy + dz
        l_dot_d = lx * dx + ly * dy + lz * dz
        lamp_rays.append(
            _LampRays(
                two_p_dot_l=_readonly(2.0 * (x * lx + y * ly + lz)),
                p_dot_d=_readonly(p_dot_d),
                l_dot_l=lx * lx + ly * ly + lz * lz,
                l_dot_d=l_dot_d,
                power=lamp.power,
                exponent=m,
                cos_never_negative=bool(p_dot_d.min() >= 0.0 and l_dot_d <= 0.0),
            )
        )
    return _RayGeometry(
        ray_len=_readonly(ray_len),
        ray_len2=_readonly(ray_len2),
        veil=_readonly(veil),
        lamps=tuple(lamp_rays),
    )


@functools.lru_cache(maxsize=1)
def _normal_lut() -> np.ndarray:
    """Look-up table, shape (1, 256) float32, from a uniform byte to a normal deviate of variance
    1/2: the sum of two is a standard normal to within the 65536-point discretisation (tails cut
    at 3.8 sigma), several times faster than ``Generator.standard_normal`` for a whole frame."""
    q = ndtri((np.arange(256, dtype=np.float64) + 0.5) / 256.0)
    q *= math.sqrt(0.5) / q.std()
    out = q.astype(np.float32).reshape(1, 256)
    out.setflags(write=False)
    return out


# ---------------------------------------------------------------------------------------------
# Input checks.


def _check_inputs(
    rgb: object, depth_m: object, K: object, model: object, rng: object
) -> np.ndarray:
    """Raise ``WaterModelError`` naming the first bad argument; return ``K`` as float64."""
    if not isinstance(rgb, np.ndarray) or rgb.dtype != np.uint8:
        kind = rgb.dtype if isinstance(rgb, np.ndarray) else type(rgb).__name__
        raise WaterModelError(f"rgb: expected a uint8 numpy array, got {kind}")
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.shape[0] < 1 or rgb.shape[1] < 1:
        raise WaterModelError(f"rgb: expected shape (H, W, 3), got {rgb.shape}")
    h, w = rgb.shape[:2]
    if not isinstance(depth_m, np.ndarray) or depth_m.dtype.kind not in "fiu":
        kind = depth_m.dtype if isinstance(depth_m, np.ndarray) else type(depth_m).__name__
        raise WaterModelError(f"depth_m: expected a real numpy array, got {kind}")
    if depth_m.shape != (h, w):
        raise WaterModelError(f"depth_m: expected shape {(h, w)} to match rgb, got {depth_m.shape}")
    try:
        K64 = np.array(K, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise WaterModelError(f"K: expected a 3x3 matrix of numbers, got {K!r}") from exc
    if K64.shape != (3, 3) or not np.all(np.isfinite(K64)):
        raise WaterModelError(f"K: expected a finite 3x3 matrix, got shape {K64.shape}")
    if K64[0, 0] <= 0.0 or K64[1, 1] <= 0.0:
        raise WaterModelError(f"K: expected fx, fy > 0, got {K64[0, 0]}, {K64[1, 1]}")
    if K64[1, 0] != 0.0 or np.any(K64[2] != (0.0, 0.0, 1.0)):
        raise WaterModelError(f"K: expected pinhole form [[fx s cx] [0 fy cy] [0 0 1]], got {K64}")
    if not isinstance(model, WaterModel):
        raise WaterModelError(f"model: expected a WaterModel, got {type(model).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise WaterModelError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
    if depth_m.dtype.kind == "f":
        if np.isnan(depth_m).any():
            raise WaterModelError("depth_m: expected no NaN (use +inf for open water)")
        if not bool((depth_m > 0.0).all()):
            raise WaterModelError("depth_m: expected depths > 0 m (or +inf for open water)")
    elif not bool((depth_m > 0).all()):
        raise WaterModelError("depth_m: expected depths > 0 m")
    return K64


# ---------------------------------------------------------------------------------------------
# The model.


def degrade(
    rgb: np.ndarray,
    depth_m: np.ndarray,
    K: np.ndarray,
    model: WaterModel,
    rng: np.random.Generator,
) -> np.ndarray:
    """Turn a clean render into what the camera would see underwater.

    Args:
        rgb: Clean render, shape (H, W, 3), uint8, RGB; read as albedo under uniform white light.
        depth_m: Depth of each pixel along the optical axis (camera-frame z), shape (H, W),
            metres, > 0. Values >= ``OPEN_WATER_DEPTH_M`` or +inf are open water: the ray
            meets no surface and sees the veil of infinitely deep water.
        K: Pinhole intrinsics ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]``, shape (3, 3), pixels.
        model: Water, lamps and sensor.
        rng: Source of all randomness (marine snow, then noise); advanced by the call.

    Returns:
        A new image, shape (H, W, 3), uint8, RGB. Equal inputs and generator states give equal
        bytes. For ``WaterType.NONE`` a copy of ``rgb``, and ``rng`` is not used.

    Raises:
        WaterModelError: If an argument has the wrong type, shape or range; the message names it.
    """
    K64 = _check_inputs(rgb, depth_m, K, model, rng)
    if model.water is WaterType.NONE:
        return rgb.copy()
    h, w = depth_m.shape
    optics = model.water.optics
    geo = _geometry(h, w, K64.tobytes(), model.lamps)
    c = model.attenuation_per_m
    ambient = model.ambient * np.array(optics.ambient_rgb)
    dn = 255.0 * model.exposure

    # One scratch block for every full-frame temporary: fresh memory costs page faults, which
    # were ~20% of the run time with one allocation per temporary.
    work = np.empty((_N_SCRATCH, h, w), np.float32)
    trans, lamp_lit, img = work[0:3], work[3:6], work[6:9]  # (3, H, W) each
    r, zz_p2, dist2, dist, cos = work[9:14]  # (H, W) each; work[14] is for the blur
    z = work[15]

    # Depth >= OPEN_WATER_DEPTH_M: no surface on the ray, only water, so the transmission is 0.
    # Other depths are capped where the most attenuated channel's optical depth reaches
    # _MAX_OPTICAL_DEPTH: farther, nothing visible changes, and exp() stays off its slow path
    # (huge arguments, subnormal products).
    z[:] = depth_m
    open_px = z >= np.float32(OPEN_WATER_DEPTH_M)
    any_open = bool(open_px.any())
    c_max = float(c.max())
    z_cap = _OPEN_WATER_RANGE_M
    if c_max > 0.0:
        z_cap = min(z_cap, _MAX_OPTICAL_DEPTH / c_max)
    np.minimum(z, np.float32(z_cap), out=z)
    cv2.multiply(z, geo.ray_len, dst=r)
    for k in range(3):
        cv2.multiply(r, -c[k], dst=trans[k])
    _exp3(trans)  # exp(-c r)
    if any_open:
        surface = np.subtract(np.float32(1.0), open_px, dtype=np.float32)
        for k in range(3):
            trans[k] *= surface
    # Lamp irradiance at each pixel's surface point, (3, H, W), relative.
    lit = img  # free until the image is composed
    n_lit = 0
    cv2.multiply(z, z, dst=zz_p2)
    zz_p2 *= geo.ray_len2
    for lamp in geo.lamps:
        if lamp.power == 0.0:
            continue
        # |z p - l|^2 = z^2 |p|^2 - 2 z p.l + |l|^2;  cos = (z p.d - l.d) / |z p - l|
        cv2.multiply(z, lamp.two_p_dot_l, dst=dist2)
        cv2.addWeighted(zz_p2, 1.0, dist2, -1.0, lamp.l_dot_l, dst=dist2)
        np.maximum(dist2, np.float32(_MIN_LAMP_DISTANCE_M**2), out=dist2)
        cv2.sqrt(dist2, dst=dist)
        cv2.multiply(z, lamp.p_dot_d, dst=cos)
        if lamp.l_dot_d != 0.0:
            cos -= np.float32(lamp.l_dot_d)
        cv2.divide(cos, dist, dst=cos)
        if not lamp.cos_never_negative:
            np.maximum(cos, 0.0, out=cos)
        np.power(cos, np.float32(lamp.exponent), out=cos)
        weight = cv2.divide(cos, dist2, dst=cos, scale=lamp.power)  # P beam / dist^2
        for k in range(3):
            cv2.multiply(dist, -c[k], dst=lit[k])
        _exp3(lit)  # exp(-c dist)
        for k in range(3):
            if n_lit == 0:
                cv2.multiply(lit[k], weight, dst=lamp_lit[k])
            else:
                cv2.accumulateProduct(lit[k], weight, lamp_lit[k])
        n_lit += 1

    # I = t (exposure J (ambient + lamp) - a - b V e^(-kappa r)) + a + b V, (3, H, W), DN: direct
    # signal plus daylight veil a (1 - t) plus lamp veil b V (1 - t e^(-kappa r)).
    binf = np.array(optics.backscatter_rgb)
    # Without water (turbidity 0) open water is black, not the limit of ever thinner water.
    veil_a = dn * binf * ambient if c_max > 0.0 else np.zeros(3)
    veil_b = dn * binf * c / (c + LAMP_VEIL_DECAY_PER_M)
    veil_near = zz_p2
    cv2.multiply(r, -LAMP_VEIL_DECAY_PER_M, dst=veil_near)
    np.maximum(veil_near, np.float32(-_MAX_VEIL_DECAY), out=veil_near)
    cv2.exp(veil_near, dst=veil_near)
    veil_near *= geo.veil
    albedo, x = dist2, dist
    for k, plane in enumerate(cv2.split(rgb)):
        albedo[:] = plane
        if n_lit:
            cv2.multiply(albedo, lamp_lit[k], dst=x, scale=model.exposure)
            if ambient[k] > 0.0:
                cv2.scaleAdd(albedo, model.exposure * ambient[k], x, dst=x)
        else:
            np.multiply(albedo, np.float32(model.exposure * ambient[k]), out=x)
        cv2.addWeighted(x, 1.0, veil_near, -veil_b[k], -veil_a[k], dst=x)
        x *= trans[k]
        cv2.addWeighted(x, 1.0, geo.veil, veil_b[k], veil_a[k], dst=img[k])

    if model.blur_px > 0.0:
        sigma_per_m = model.blur_px * model.turbidity * optics.forward_scatter
        _forward_scatter(img, r, sigma_per_m, work[10:15])
    if model.marine_snow_per_m3 > 0.0:
        _add_marine_snow(img, z, K64, model, ambient, dn, rng)
    if model.noise_sigma > 0.0 or model.shot_noise_factor > 0.0:
        _add_noise(img, model.noise_sigma, model.shot_noise_factor, rng, trans, lamp_lit)
    return _to_uint8(img)


def _exp3(x: np.ndarray) -> np.ndarray:
    """``exp`` of a (3, H, W) float32 array in place (OpenCV's is faster than NumPy's)."""
    flat = x.reshape(-1, x.shape[-1])
    cv2.exp(flat, dst=flat)
    return x


def _forward_scatter(img: np.ndarray, r: np.ndarray, sigma_per_m: float, work: np.ndarray) -> None:
    """Blur growing with range, in place: the image blended, piecewise linearly in range, with
    copies blurred as at ``BLUR_LEVEL_RANGES_M``.

    Args:
        img: Image, shape (3, H, W), float32, DN; overwritten.
        r: Range of each pixel, shape (H, W), float32, m.
        sigma_per_m: Gaussian sigma per metre of range, pixels.
        work: Scratch, shape (>= 5, H, W), float32.
    """
    r1, r2 = BLUR_LEVEL_RANGES_M
    sigma1, sigma2 = sigma_per_m * r1, sigma_per_m * r2
    if sigma2 < _MIN_BLUR_SIGMA_PX:
        return
    # out = sharp (1 - w1) + blur1 (w1 - w2) + blur2 w2; w1, w2 ramp from 0 to 1 over [0, r1]
    # and [r1, r2].
    w_sharp, w_1, w_2, blur_1, blur_2 = work[:5]
    cv2.multiply(r, 1.0 / r1, dst=w_1)
    np.minimum(w_1, np.float32(1.0), out=w_1)
    cv2.addWeighted(r, 1.0 / (r2 - r1), r, 0.0, -r1 / (r2 - r1), dst=w_2)
    np.clip(w_2, np.float32(0.0), np.float32(1.0), out=w_2)
    np.subtract(np.float32(1.0), w_1, out=w_sharp)
    w_1 -= w_2
    blur_at_r1 = sigma1 >= _MIN_BLUR_SIGMA_PX
    if not blur_at_r1:
        w_sharp += w_1  # no visible blur at r1: the sharp image stands in for that copy
    for k in range(3):
        sharp = img[k]
        _gaussian_blur(sharp, sigma2, blur_2)
        if blur_at_r1:
            _gaussian_blur(sharp, sigma1, blur_1)
        sharp *= w_sharp
        if blur_at_r1:
            cv2.accumulateProduct(blur_1, w_1, sharp)
        cv2.accumulateProduct(blur_2, w_2, sharp)


def _gaussian_blur(src: np.ndarray, sigma_px: float, dst: np.ndarray) -> None:
    """Gaussian blur of an (H, W) float32 image; wide ones through a half-resolution pyramid
    level (the two 5-tap pyramid filters add a variance of 1 px^2 each)."""
    if sigma_px < 2.5:
        cv2.GaussianBlur(src, (0, 0), sigma_px, dst=dst, borderType=cv2.BORDER_REFLECT)
        return
    small = cv2.pyrDown(src, borderType=cv2.BORDER_REFLECT)
    cv2.GaussianBlur(
        small, (0, 0), math.sqrt(sigma_px**2 - 2.0) / 2.0, dst=small, borderType=cv2.BORDER_REFLECT
    )
    cv2.pyrUp(small, dst=dst, dstsize=(src.shape[1], src.shape[0]))


def _add_marine_snow(
    img: np.ndarray,
    z: np.ndarray,
    K: np.ndarray,
    model: WaterModel,
    ambient: np.ndarray,
    dn: float,
    rng: np.random.Generator,
) -> None:
    """Add lamp-lit flocs in front of the scene to ``img`` ((3, H, W) float32 DN) in place.

    Flocs are uniform in the frustum between ``SNOW_NEAR_M`` and ``snow_max_range_m``; each is a
    soft disc (a Gaussian with the disc's variance plus ``SNOW_SOFTNESS_PX`` squared, holding the
    disc's energy, so sub-pixel flocs fade rather than vanish), added only on pixels whose scene
    depth ``z`` ((H, W) float32, m) is beyond the floc.
    """
    h, w = z.shape
    near3, far3 = SNOW_NEAR_M**3, model.snow_max_range_m**3
    volume_m3 = h * w / (K[0, 0] * K[1, 1]) * (far3 - near3) / 3.0
    n = int(rng.poisson(model.marine_snow_per_m3 * volume_m3))
    if n == 0:
        return
    s = rng.random((4, n))
    u = s[0] * w - 0.5
    v = s[1] * h - 0.5
    zp = np.cbrt(near3 + s[2] * (far3 - near3))  # uniform in the frustum volume
    d_min, d_max = SNOW_DIAMETER_M
    diameter = d_min * (d_max / d_min) ** s[3]
    ray = np.linalg.solve(K, np.stack([u, v, np.ones(n)]))
    X = ray * zp  # (3, n), camera frame, m
    c = model.attenuation_per_m[:, None]
    illum = np.repeat(ambient[:, None], n, axis=1)
    for lamp in model.lamps:
        q = X - np.array(lamp.position_m)[:, None]
        dist = np.maximum(np.linalg.norm(q, axis=0), _MIN_LAMP_DISTANCE_M)
        cos = np.maximum(np.array(lamp.direction) @ q / dist, 0.0)
        illum += lamp.power * cos**lamp.beam_exponent / dist**2 * np.exp(-c * dist)
    radiance = SNOW_ALBEDO * dn * illum * np.exp(-c * zp * np.linalg.norm(ray, axis=0))
    radius_px = 0.5 * diameter * math.sqrt(K[0, 0] * K[1, 1]) / zp
    var_px2 = radius_px**2 / 4.0 + SNOW_SOFTNESS_PX**2
    peak = radiance * (radius_px**2 / (2.0 * var_px2))  # disc energy pi r^2 L over 2 pi var
    half = np.ceil(3.0 * np.sqrt(var_px2)).astype(int)
    drawn = np.flatnonzero(peak.max(axis=0) >= SNOW_MIN_PEAK_DN)
    z_flat, out = z.reshape(-1), img.reshape(3, -1)
    for size in np.unique(half[drawn]):  # flocs with equal footprints, drawn together
        sel = drawn[half[drawn] == size]
        offsets = np.arange(-size, size + 2)
        xs = np.floor(u[sel]).astype(int)[:, None] + offsets  # (n, P) pixel columns
        ys = np.floor(v[sel]).astype(int)[:, None] + offsets
        gx = np.exp((xs - u[sel, None]) ** 2 * (-0.5 / var_px2[sel, None])) * (xs >= 0) * (xs < w)
        gy = np.exp((ys - v[sel, None]) ** 2 * (-0.5 / var_px2[sel, None])) * (ys >= 0) * (ys < h)
        idx = np.clip(ys, 0, h - 1)[:, :, None] * w + np.clip(xs, 0, w - 1)[:, None, :]
        blob = gy[:, :, None] * gx[:, None, :]  # (n, P, P), zero off the image
        blob *= z_flat[idx] > zp[sel, None, None]  # hidden behind nearer scene geometry
        for k in range(3):
            np.add.at(out[k], idx, (blob * peak[k, sel, None, None]).astype(np.float32))


def _add_noise(
    img: np.ndarray,
    sigma_dn: float,
    shot_factor: float,
    rng: np.random.Generator,
    work_a: np.ndarray,
    work_b: np.ndarray,
) -> None:
    """Add read plus shot noise to ``img`` ((3, H, W) float32 DN) in place.

    ``work_a`` and ``work_b`` are scratch of the same shape and dtype as ``img``.
    """
    flat = img.reshape(-1, img.shape[-1])
    noise = work_a.reshape(flat.shape)
    tmp = work_b.reshape(flat.shape)
    # Full-range 64-bit integers are the generator's fastest bulk output.
    n_bytes = 2 * flat.size
    words = rng.integers(0, 2**64 - 1, -(-n_bytes // 8), dtype=np.uint64, endpoint=True)
    raw = words.astype("<u8", copy=False).view(np.uint8)[:n_bytes].reshape(2, *flat.shape)
    lut = _normal_lut()
    cv2.LUT(raw[0], lut, dst=noise)
    cv2.LUT(raw[1], lut, dst=tmp)
    noise += tmp
    if shot_factor > 0.0:
        # std = sqrt(sigma^2 + shot * max(signal, 0))
        std = np.maximum(flat, np.float32(0.0), out=tmp)
        cv2.addWeighted(std, shot_factor, std, 0.0, sigma_dn**2, dst=std)
        cv2.sqrt(std, dst=std)
        cv2.accumulateProduct(noise, std, flat)
    else:
        cv2.scaleAdd(noise, sigma_dn, flat, dst=flat)


def _to_uint8(img: np.ndarray) -> np.ndarray:
    """(3, H, W) float32 DN to (H, W, 3) uint8, rounded and clipped to [0, 255]."""
    np.maximum(img, 0.0, out=img)
    flat = img.reshape(-1, img.shape[-1])
    planes = cv2.convertScaleAbs(flat).reshape(img.shape)  # rounds, saturates at 255
    return cv2.merge([planes[0], planes[1], planes[2]])
