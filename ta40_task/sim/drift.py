"""Motion of the arm base: where the ROV docked, and how it drifts while it holds station.

Frames (right-handed; metres and radians):

* ``dock_nominal``: the nominal docked pose of the arm base, fixed in the world.
* ``dock``: where the base actually settled when the vehicle docked,
  ``T_world_dock = T_world_dock_nominal @ offset_to_transform(docking_offset)``.
* ``base``: the arm base now, drifting about ``dock``,
  ``T_world_base(t) = T_world_dock @ offset_to_transform(drift(t))``.

A pose offset is a 6-vector ``(x, y, z, roll, pitch, yaw)``, metres and radians, of a child frame
in a parent frame (``docking_offset`` is ``dock`` in ``dock_nominal``, ``drift(t)`` is ``base`` in
``dock``); see ``offset_to_transform``. "Horizontal" means the x-y plane of these frames: the base z
axis is taken to be vertical when the vehicle sits level at its nominal pose.

Modelling assumption: the base motion is prescribed. The ROV's station keeping is represented by
this stochastic motion alone; the arm's reaction forces and moments on the vehicle are ignored, so
nothing the manipulator does moves the base.

Randomness comes only from the ``numpy.random.Generator`` passed in. ``DriftProcess`` draws from two
children spawned from it (``Generator.spawn``), one for the Gauss-Markov noise and one for the
gusts. So the caller's own stream is untouched by the drift, whatever the profile, and a SURGE
process has the same Gauss-Markov part as a STATION_KEEPING one built from an equal generator.
"""

from __future__ import annotations

import dataclasses
import enum
import itertools
import math
from numbers import Integral, Real

import numpy as np
from scipy.signal import lfilter

from ta40_task.errors import TA40Error

OFFSET_DIM = 6
"""Length of a pose offset ``(x, y, z, roll, pitch, yaw)``."""

BLOCK_STEPS = 4096
"""Steps of random numbers ``DriftProcess`` generates at a time. ``step()`` and ``sample()`` read
the same blocks, which is what makes them agree bitwise; changing it changes what a seed gives."""

_GIMBAL_COS_TOL = 1e-12
"""Below this |cos(pitch)|, roll and yaw are not separable; ``transform_to_offset`` sets roll 0."""

_RIGID_TOL = 1e-9


class DriftConfigError(TA40Error, ValueError):
    """A base-motion parameter or argument (envelope, drift, time step, array) is invalid."""


# --- validation helpers ----------------------------------------------------------------------


def _scalar(name: str, value: object, *, positive: bool = False) -> float:
    """A finite real number, non-negative (or positive), as float."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise DriftConfigError(f"{name}: expected a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise DriftConfigError(f"{name}: expected a finite number, got {v}")
    if positive and v <= 0.0:
        raise DriftConfigError(f"{name}: expected a value > 0, got {v}")
    if v < 0.0:
        raise DriftConfigError(f"{name}: expected a value >= 0, got {v}")
    return v


def _axes(name: str, value: object, n: int, *, positive: bool = False) -> tuple[float, ...]:
    """A scalar (repeated n times) or a length-n sequence of numbers, as an n-tuple of floats."""
    if isinstance(value, Real) and not isinstance(value, bool):
        return (_scalar(name, value, positive=positive),) * n
    try:
        items = tuple(value)  # type: ignore[arg-type]
    except TypeError as exc:
        raise DriftConfigError(
            f"{name}: expected a number or a sequence of {n} numbers, got {value!r}"
        ) from exc
    if len(items) != n:
        raise DriftConfigError(
            f"{name}: expected a number or a sequence of {n} numbers, got {len(items)} values"
        )
    return tuple(_scalar(f"{name}[{i}]", v, positive=positive) for i, v in enumerate(items))


def _check_rng(rng: object) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise DriftConfigError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
    return rng


def _finite_array(name: str, value: object, tail: tuple[int, ...]) -> np.ndarray:
    """A float array whose trailing shape is ``tail`` and whose entries are finite."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DriftConfigError(f"{name}: expected a float array, got {value!r}") from exc
    if arr.ndim < len(tail) or arr.shape[arr.ndim - len(tail) :] != tail:
        want = ", ".join(str(d) for d in tail)
        raise DriftConfigError(f"{name}: expected shape (..., {want}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DriftConfigError(f"{name}: expected finite values")
    return arr


def _rigid(name: str, value: object) -> np.ndarray:
    """A (4, 4) rigid transform (orthonormal right-handed R, last row 0 0 0 1), as a copy."""
    T = _finite_array(name, value, (4, 4))
    if T.shape != (4, 4):
        raise DriftConfigError(f"{name}: expected shape (4, 4), got {T.shape}")
    R = T[:3, :3]
    if (
        np.abs(R.T @ R - np.eye(3)).max() > _RIGID_TOL
        or np.linalg.det(R) <= 0.0
        or np.abs(T[3] - (0.0, 0.0, 0.0, 1.0)).max() > 0.0
    ):
        raise DriftConfigError(f"{name}: expected a rigid transform (orthonormal R, det +1)")
    return T.copy()


def _n_steps(value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral) or value < 0:
        raise DriftConfigError(f"n_steps: expected an integer >= 0, got {value!r}")
    return int(value)


# --- pose offsets ----------------------------------------------------------------------------


def offset_to_transform(offset: np.ndarray) -> np.ndarray:
    """Homogeneous transform of pose offsets.

    The rotation is ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (intrinsic z-y'-x'', i.e. yaw first
    about the parent z axis, then pitch about the new y, then roll about the newest x); the
    translation is ``(x, y, z)`` in the parent frame. A zero offset gives exactly the identity.

    Args:
        offset: Pose offsets ``(x, y, z, roll, pitch, yaw)`` of a child frame in its parent frame,
            shape (..., 6), metres and radians.

    Returns:
        ``T_parent_child``, shape (..., 4, 4), metres.

    Raises:
        DriftConfigError: If ``offset`` is mis-shaped or not finite.
    """
    o = _finite_array("offset", offset, (OFFSET_DIM,))
    cr, sr = np.cos(o[..., 3]), np.sin(o[..., 3])
    cp, sp = np.cos(o[..., 4]), np.sin(o[..., 4])
    cy, sy = np.cos(o[..., 5]), np.sin(o[..., 5])
    T = np.zeros((*o.shape[:-1], 4, 4))
    T[..., 0, 0] = cy * cp
    T[..., 0, 1] = cy * sp * sr - sy * cr
    T[..., 0, 2] = cy * sp * cr + sy * sr
    T[..., 1, 0] = sy * cp
    T[..., 1, 1] = sy * sp * sr + cy * cr
    T[..., 1, 2] = sy * sp * cr - cy * sr
    T[..., 2, 0] = -sp
    T[..., 2, 1] = cp * sr
    T[..., 2, 2] = cp * cr
    T[..., :3, 3] = o[..., :3]
    T[..., 3, 3] = 1.0
    return T


def transform_to_offset(T: np.ndarray) -> np.ndarray:
    """Pose offsets of homogeneous transforms; the inverse of ``offset_to_transform``.

    Angles come back with roll and yaw in [-pi, pi] and pitch in [-pi/2, pi/2]. At pitch = +-pi/2
    (gimbal lock) roll is set to 0 and the whole rotation about z is put in yaw. Only the rotation
    and translation parts of ``T`` are read; ``R`` is assumed orthonormal.

    Args:
        T: ``T_parent_child``, shape (..., 4, 4), metres.

    Returns:
        Offsets ``(x, y, z, roll, pitch, yaw)``, shape (..., 6), metres and radians.

    Raises:
        DriftConfigError: If ``T`` is mis-shaped or not finite.
    """
    T = _finite_array("T", T, (4, 4))
    R = T[..., :3, :3]
    cos_pitch = np.hypot(R[..., 0, 0], R[..., 1, 0])
    locked = cos_pitch < _GIMBAL_COS_TOL
    out = np.empty((*T.shape[:-2], OFFSET_DIM))
    out[..., :3] = T[..., :3, 3]
    out[..., 3] = np.where(locked, 0.0, np.arctan2(R[..., 2, 1], R[..., 2, 2]))
    # atan2 against the column norm stays accurate near +-pi/2, where arcsin does not.
    out[..., 4] = np.arctan2(-R[..., 2, 0], cos_pitch)
    out[..., 5] = np.where(
        locked, np.arctan2(-R[..., 0, 1], R[..., 1, 1]), np.arctan2(R[..., 1, 0], R[..., 0, 0])
    )
    return out


# --- docking envelope ------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class DockingEnvelope:
    """Box of docking offsets: how far from nominal the vehicle may settle when it docks.

    Each field is a half-width; an offset is inside when ``|offset_i| <= half_width_i`` on every
    axis. A scalar ``pos_mm`` is repeated on x, y and z; it is stored as a 3-tuple.

    Attributes:
        pos_mm: Half-widths of x, y, z in the nominal docked base frame, millimetres, >= 0.
        roll_deg: Half-width of roll, degrees, in [0, 180].
        pitch_deg: Half-width of pitch, degrees, in [0, 90).
        yaw_deg: Half-width of yaw, degrees, in [0, 180].
    """

    pos_mm: tuple[float, ...] | float = (150.0, 150.0, 150.0)
    roll_deg: float = 2.0
    pitch_deg: float = 2.0
    yaw_deg: float = 5.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "pos_mm", _axes("pos_mm", self.pos_mm, 3))
        for field, upper, closed in (
            ("roll_deg", 180.0, True),
            ("pitch_deg", 90.0, False),  # pitch beyond 90 deg would not round-trip as an offset
            ("yaw_deg", 180.0, True),
        ):
            v = _scalar(field, getattr(self, field))
            if v > upper or (not closed and v == upper):
                bound = f"<= {upper}" if closed else f"< {upper}"
                raise DriftConfigError(f"{field}: expected a value {bound}, got {v}")
            object.__setattr__(self, field, v)

    @classmethod
    def from_config(cls, envelope) -> DockingEnvelope:
        """From an environment file's ``drift.envelope`` section."""
        return cls(pos_mm=envelope.pos_mm, roll_deg=envelope.roll_deg,
                   pitch_deg=envelope.pitch_deg, yaw_deg=envelope.yaw_deg)  # fmt: skip

    @property
    def half_widths(self) -> np.ndarray:
        """Half-widths of ``(x, y, z, roll, pitch, yaw)``, shape (6,), metres and radians."""
        pos = np.asarray(self.pos_mm) * 1e-3
        rot = np.radians([self.roll_deg, self.pitch_deg, self.yaw_deg])
        return np.concatenate([pos, rot])

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """A docking offset drawn uniformly from the box (independently on each axis).

        Args:
            rng: Source of randomness; six uniforms are drawn from it.

        Returns:
            Offset of ``dock`` in ``dock_nominal``, shape (6,), metres and radians.
        """
        h = self.half_widths
        return _check_rng(rng).uniform(-h, h)

    def corners(self) -> np.ndarray:
        """Every corner of the box, for validation sweeps.

        Returns:
            Offsets, shape (64, 6), metres and radians: all ``2**6`` sign combinations of the
            half-widths, in ``itertools.product((-1, 1), repeat=6)`` order. Rows are distinct when
            every half-width is non-zero.
        """
        signs = np.array(list(itertools.product((-1.0, 1.0), repeat=OFFSET_DIM)))
        return signs * self.half_widths


# --- drift -----------------------------------------------------------------------------------


class DriftProfile(enum.Enum):
    """What moves the base away from its nominal docked pose."""

    NONE = "none"
    """No docking offset and no drift: the base sits exactly at the nominal pose."""
    DOCKED = "docked"
    """The static docking offset only."""
    STATION_KEEPING = "station_keeping"
    """Docking offset plus a first-order Gauss-Markov drift on all six axes."""
    SURGE = "surge"
    """Station keeping plus occasional current gusts (raised-cosine horizontal pulses)."""

    @property
    def has_docking_offset(self) -> bool:
        """Whether the base is moved by a docking offset drawn from the envelope."""
        return self is not DriftProfile.NONE

    @property
    def has_gauss_markov(self) -> bool:
        """Whether the base drifts with the Gauss-Markov process."""
        return self in (DriftProfile.STATION_KEEPING, DriftProfile.SURGE)

    @property
    def has_gusts(self) -> bool:
        """Whether current gusts are added."""
        return self is DriftProfile.SURGE


@dataclasses.dataclass(frozen=True)
class DriftParams:
    """Parameters of the base drift.

    The Gauss-Markov process on each axis ``i`` is stationary with std ``sigma_i`` and
    autocorrelation ``exp(-|lag| / tau_i)``. A gust is a displacement pulse
    ``A * (1 - cos(2 pi (t - t0) / D)) / 2`` for ``t0 <= t < t0 + D`` along a horizontal direction
    drawn uniformly in [0, 2 pi), with a yaw pulse of the same shape whose peak is drawn uniformly
    in ``[-gust_yaw_deg, gust_yaw_deg]``; gust starts ``t0`` are Poisson arrivals. Overlapping gusts
    add. All parameters are validated whatever the profile; those a profile does not use are
    ignored.

    Attributes:
        profile: Which components are active.
        sigma_mm: Stationary std of x, y, z, millimetres, >= 0; a scalar or a 3-tuple (stored as a
            3-tuple).
        sigma_deg: Stationary std of roll, pitch, yaw, degrees, >= 0; a scalar or a 3-tuple
            (stored as a 3-tuple).
        tau_s: Correlation time, seconds, > 0; a scalar or a 6-tuple in offset order
            ``(x, y, z, roll, pitch, yaw)`` (stored as a 6-tuple).
        gust_rate_per_min: Mean number of gust arrivals per minute, >= 0.
        gust_amplitude_mm: Peak horizontal displacement of one gust, millimetres, >= 0.
        gust_duration_s: Length of one gust pulse, seconds, > 0.
        gust_yaw_deg: Largest peak yaw of one gust, degrees, >= 0.
        smoothing_s: Response time of the vehicle, seconds, >= 0: the Gauss-Markov motion is
            passed through a first-order low-pass with this time constant, because a 4-tonne
            vehicle cannot follow the process's rough, unbounded-velocity paths. The process's
            own std is raised by ``sqrt((tau + smoothing) / tau)`` so that the base motion keeps
            std ``sigma``; its autocorrelation stays ``exp(-|lag| / tau)`` to within
            ``smoothing / tau`` at lags beyond a few ``smoothing_s``. 0 turns it off.
    """

    profile: DriftProfile
    sigma_mm: tuple[float, ...] | float = 10.0
    sigma_deg: tuple[float, ...] | float = 0.3
    tau_s: tuple[float, ...] | float = 10.0
    gust_rate_per_min: float = 2.0
    gust_amplitude_mm: float = 40.0
    gust_duration_s: float = 6.0
    gust_yaw_deg: float = 1.0
    smoothing_s: float = 0.5

    def __post_init__(self) -> None:
        if not isinstance(self.profile, DriftProfile):
            raise DriftConfigError(f"profile: expected a DriftProfile member, got {self.profile!r}")
        object.__setattr__(self, "sigma_mm", _axes("sigma_mm", self.sigma_mm, 3))
        object.__setattr__(self, "sigma_deg", _axes("sigma_deg", self.sigma_deg, 3))
        object.__setattr__(self, "tau_s", _axes("tau_s", self.tau_s, OFFSET_DIM, positive=True))
        for field, positive in (
            ("gust_rate_per_min", False),
            ("gust_amplitude_mm", False),
            ("gust_duration_s", True),
            ("gust_yaw_deg", False),
            ("smoothing_s", False),
        ):
            object.__setattr__(self, field, _scalar(field, getattr(self, field), positive=positive))

    @property
    def sigma(self) -> np.ndarray:
        """Stationary std per offset axis, shape (6,), metres (x, y, z) and radians (angles)."""
        return np.concatenate([np.asarray(self.sigma_mm) * 1e-3, np.radians(self.sigma_deg)])

    @property
    def tau(self) -> np.ndarray:
        """Correlation time per offset axis, shape (6,), seconds."""
        return np.asarray(self.tau_s, dtype=float)


class DriftProcess:
    """The drift offset of the base in the docked frame, one time step at a time or in batches.

    The Gauss-Markov part uses the exact discretisation of an Ornstein-Uhlenbeck process,
    ``x[k+1] = phi x[k] + sigma sqrt(1 - phi^2) w[k]`` with ``phi = exp(-dt/tau)`` and
    ``w[k] ~ N(0, 1)``, per axis, and starts in its stationary distribution
    ``x[0] ~ N(0, sigma^2)``.
    Gusts that would have started in ``(-gust_duration_s, 0]`` are drawn too, so the statistics are
    right from t = 0. For NONE and DOCKED the drift is identically zero.

    The motion is prescribed: the arm's reaction forces on the vehicle are ignored (the ROV's
    station keeping is modelled as this motion alone).

    Numbers are generated ``BLOCK_STEPS`` steps at a time and both ``step()`` and ``sample()`` read
    them in order, so for equal generators any mix of calls gives bitwise the same sequence, e.g.
    ``[p.step() for _ in range(n)] == q.sample(n)``. Generation is vectorised per block (an
    ``lfilter`` per axis), so ``sample(10**6)`` takes a fraction of a second.

    Args:
        params: Drift parameters.
        dt_s: Time step, seconds, > 0.
        rng: Source of randomness; two child generators are spawned from it at construction
            (its own stream is not advanced).

    Raises:
        DriftConfigError: If an argument is invalid.
    """

    def __init__(self, params: DriftParams, dt_s: float, rng: np.random.Generator) -> None:
        if not isinstance(params, DriftParams):
            raise DriftConfigError(f"params: expected DriftParams, got {type(params).__name__}")
        self._params = params
        self._dt = _scalar("dt_s", dt_s, positive=True)
        # Separate streams: the GM noise does not depend on whether gusts are drawn.
        self._gm_rng, self._gust_rng = _check_rng(rng).spawn(2)
        profile = params.profile
        self._gm_on = profile.has_gauss_markov
        self._gusts_on = profile.has_gusts and params.gust_rate_per_min > 0.0

        tau = params.tau
        self._phi = np.exp(-self._dt / tau)
        sigma_out = params.sigma if self._gm_on else np.zeros(OFFSET_DIM)
        tau_f = params.smoothing_s
        sigma = sigma_out * np.sqrt((tau + tau_f) / tau)  # the process before the low-pass
        self._innovation_std = sigma * np.sqrt(-np.expm1(-2.0 * self._dt / tau))
        self._alpha = math.exp(-self._dt / tau_f) if tau_f > 0 else 0.0

        self._gust_rate_per_s = params.gust_rate_per_min / 60.0
        self._gust_amp_m = params.gust_amplitude_mm * 1e-3
        self._gust_yaw_rad = math.radians(params.gust_yaw_deg)
        self._gust_dur = params.gust_duration_s
        # Gusts that may still act on steps not yet generated: start, direction, yaw peak.
        self._active = np.empty((0, 3))
        self._gust_log: list[np.ndarray] = []

        self._k = 0  # index of the current step; t = k * dt
        self._k_generated = 0  # last step index already generated
        self._block = np.empty((0, OFFSET_DIM))
        self._pos = 0
        if self._gm_on:
            # Joint stationary start of the process x and its low-passed value y:
            # var y = cov(x, y) = sigma_out^2.
            z = self._gm_rng.standard_normal((2, OFFSET_DIM))
            self._gm_last = sigma * z[0]
            ratio = tau / (tau + tau_f)  # (sigma_out / sigma)^2, also when an axis has sigma 0
            self._smooth_last = ratio * self._gm_last + sigma_out * np.sqrt(1 - ratio) * z[1]
        else:
            self._gm_last = self._smooth_last = np.zeros(OFFSET_DIM)
        offset0 = self._smooth_last.copy()
        if self._gusts_on:
            self._draw_gusts(-self._gust_dur, 0.0)
            offset0 += self._gust_displacement(np.zeros(1))[0]
        self._offset = offset0

    # -- public --

    @property
    def params(self) -> DriftParams:
        """The drift parameters."""
        return self._params

    @property
    def dt_s(self) -> float:
        """Time step, seconds."""
        return self._dt

    @property
    def t_s(self) -> float:
        """Time of the current offset, seconds (``k * dt_s`` after k steps)."""
        return self._k * self._dt

    @property
    def offset(self) -> np.ndarray:
        """Current drift offset of ``base`` in ``dock``, shape (6,), metres and radians (a copy)."""
        return self._offset.copy()

    @property
    def gust_start_times_s(self) -> np.ndarray:
        """Start times of every gust begun at or before ``t_s``, shape (n_gusts,), seconds.

        Includes the gusts drawn at construction to start in ``(-gust_duration_s, 0]``. Empty
        unless the profile is SURGE.
        """
        if not self._gust_log:
            return np.empty(0)
        starts = np.concatenate(self._gust_log)
        return starts[starts <= self.t_s]

    def step(self) -> np.ndarray:
        """Advance one time step.

        Returns:
            Drift offset at the new time ``t_s``, shape (6,), metres and radians (a fresh array).
        """
        if self._pos == self._block.shape[0]:
            self._next_block()
        self._offset = self._block[self._pos]
        self._pos += 1
        self._k += 1
        return self._offset.copy()

    def sample(self, n_steps: int) -> np.ndarray:
        """Advance ``n_steps`` time steps at once; the same numbers as that many ``step()`` calls.

        Args:
            n_steps: Number of steps, >= 0.

        Returns:
            Drift offsets at times ``t_s + dt_s * (1..n_steps)`` (``t_s`` before the call), shape
            (n_steps, 6), metres and radians.
        """
        n = _n_steps(n_steps)
        out = np.empty((n, OFFSET_DIM))
        filled = 0
        while filled < n:
            if self._pos == self._block.shape[0]:
                self._next_block()
            take = min(n - filled, self._block.shape[0] - self._pos)
            out[filled : filled + take] = self._block[self._pos : self._pos + take]
            self._pos += take
            filled += take
        if n:
            self._offset = out[-1].copy()
            self._k += n
        return out

    # -- generation --

    def _next_block(self) -> None:
        """Generate steps ``k_generated + 1 .. k_generated + BLOCK_STEPS``."""
        k0 = self._k_generated
        block = np.zeros((BLOCK_STEPS, OFFSET_DIM))
        if self._gm_on:
            w = self._gm_rng.standard_normal((BLOCK_STEPS, OFFSET_DIM))
            for i in range(OFFSET_DIM):
                # y[n] = phi y[n-1] + c w[n], continuing from the last state via zi.
                block[:, i] = lfilter(
                    [self._innovation_std[i]],
                    [1.0, -self._phi[i]],
                    w[:, i],
                    zi=[self._phi[i] * self._gm_last[i]],
                )[0]
            self._gm_last = block[-1].copy()
            if self._alpha > 0.0:
                a = self._alpha
                for i in range(OFFSET_DIM):
                    block[:, i] = lfilter(
                        [1.0 - a], [1.0, -a], block[:, i], zi=[a * self._smooth_last[i]]
                    )[0]
            self._smooth_last = block[-1].copy()
        if self._gusts_on:
            t = (k0 + 1 + np.arange(BLOCK_STEPS)) * self._dt
            self._draw_gusts(k0 * self._dt, (k0 + BLOCK_STEPS) * self._dt)
            block += self._gust_displacement(t)
            self._active = self._active[self._active[:, 0] + self._gust_dur > t[-1]]
        self._block = block
        self._pos = 0
        self._k_generated = k0 + BLOCK_STEPS

    def _draw_gusts(self, t_lo: float, t_hi: float) -> None:
        """Draw the gusts starting in ``(t_lo, t_hi]`` (seconds) and add them to the active set."""
        rng = self._gust_rng
        n = int(rng.poisson(self._gust_rate_per_s * (t_hi - t_lo)))
        starts = np.sort(rng.uniform(t_lo, t_hi, n))
        direction = rng.uniform(0.0, 2.0 * math.pi, n)
        yaw_peak = rng.uniform(-1.0, 1.0, n) * self._gust_yaw_rad
        self._active = np.concatenate(
            [self._active, np.column_stack([starts, direction, yaw_peak])]
        )
        self._gust_log.append(starts)

    def _gust_displacement(self, t: np.ndarray) -> np.ndarray:
        """Sum of the active gust pulses at increasing times ``t`` (n,), seconds -> (n, 6)."""
        out = np.zeros((t.shape[0], OFFSET_DIM))
        for start, direction, yaw_peak in self._active:
            lo, hi = np.searchsorted(t, (start, start + self._gust_dur))
            if lo == hi:
                continue
            shape = 0.5 * (1.0 - np.cos((2.0 * math.pi / self._gust_dur) * (t[lo:hi] - start)))
            out[lo:hi, 0] += self._gust_amp_m * math.cos(direction) * shape
            out[lo:hi, 1] += self._gust_amp_m * math.sin(direction) * shape
            out[lo:hi, 5] += yaw_peak * shape
        return out


# --- base motion -----------------------------------------------------------------------------


class BaseMotion:
    """Pose of the drifting arm base in the world, for the simulator loop.

    At construction the docking offset is drawn from ``rng`` (always, even for NONE, where it is
    then set to zero, so a given seed gives the same docking offset whatever the profile), then the
    ``DriftProcess`` is built from the same ``rng``.
    ``T_world_base(t) = T_world_dock_nominal @ offset_to_transform(docking_offset)
    @ offset_to_transform(drift(t))``.

    Args:
        T_world_dock_nominal: Nominal docked pose of the base in the world, shape (4, 4), metres.
        envelope: Where the docking offset is drawn from.
        params: Drift parameters (the profile also decides whether there is a docking offset).
        dt_s: Time step, seconds, > 0.
        rng: Source of randomness.

    Raises:
        DriftConfigError: If an argument is invalid.
    """

    def __init__(
        self,
        T_world_dock_nominal: np.ndarray,
        envelope: DockingEnvelope,
        params: DriftParams,
        dt_s: float,
        rng: np.random.Generator,
    ) -> None:
        T_nominal = _rigid("T_world_dock_nominal", T_world_dock_nominal)
        if not isinstance(envelope, DockingEnvelope):
            raise DriftConfigError(
                f"envelope: expected DockingEnvelope, got {type(envelope).__name__}"
            )
        if not isinstance(params, DriftParams):
            raise DriftConfigError(f"params: expected DriftParams, got {type(params).__name__}")
        docking_offset = envelope.sample(rng)
        if not params.profile.has_docking_offset:
            docking_offset = np.zeros(OFFSET_DIM)
        self._T_world_dock_nominal = T_nominal
        self._docking_offset = docking_offset
        self._T_world_dock = T_nominal @ offset_to_transform(docking_offset)
        self._drift = DriftProcess(params, dt_s, rng)
        self._T_world_base = self._T_world_dock @ offset_to_transform(self._drift.offset)

    @property
    def docking_offset(self) -> np.ndarray:
        """Offset of ``dock`` in ``dock_nominal``, shape (6,), metres and radians (a copy)."""
        return self._docking_offset.copy()

    @property
    def T_world_dock_nominal(self) -> np.ndarray:
        """Nominal docked pose of the base in the world, shape (4, 4), metres (a copy)."""
        return self._T_world_dock_nominal.copy()

    @property
    def T_world_dock(self) -> np.ndarray:
        """Docked pose (nominal plus docking offset) in the world, shape (4, 4), metres (a copy)."""
        return self._T_world_dock.copy()

    @property
    def drift(self) -> DriftProcess:
        """The drift process (advance the motion through ``step``/``sample`` here, not on it)."""
        return self._drift

    @property
    def t_s(self) -> float:
        """Time of the current pose, seconds."""
        return self._drift.t_s

    @property
    def T_world_base(self) -> np.ndarray:
        """Current pose of the base in the world, shape (4, 4), metres (a copy)."""
        return self._T_world_base.copy()

    def step(self) -> np.ndarray:
        """Advance one time step.

        Returns:
            ``T_world_base`` at the new time ``t_s``, shape (4, 4), metres (a fresh array).
        """
        self._T_world_base = self._T_world_dock @ offset_to_transform(self._drift.step())
        return self._T_world_base.copy()

    def sample(self, n_steps: int) -> np.ndarray:
        """Advance ``n_steps`` time steps at once; the same poses as that many ``step()`` calls.

        Args:
            n_steps: Number of steps, >= 0.

        Returns:
            ``T_world_base`` at times ``t_s + dt_s * (1..n_steps)``, shape (n_steps, 4, 4), metres.
        """
        T = self._T_world_dock @ offset_to_transform(self._drift.sample(n_steps))
        if len(T):
            self._T_world_base = T[-1].copy()
        return T


def simulate_base_trajectory(
    T_world_dock_nominal: np.ndarray,
    envelope: DockingEnvelope,
    params: DriftParams,
    duration_s: float,
    dt_s: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Whole trajectory of the base, sampled at ``t = k dt_s`` for ``k = 0 .. duration_s / dt_s``.

    Equivalent to a ``BaseMotion`` built from the same arguments: its pose at t = 0 followed by
    its ``sample(n - 1)``.

    Args:
        T_world_dock_nominal: Nominal docked pose of the base in the world, shape (4, 4), metres.
        envelope: Where the docking offset is drawn from.
        params: Drift parameters.
        duration_s: Length of the trajectory, seconds, >= 0.
        dt_s: Time step, seconds, > 0.
        rng: Source of randomness (the docking offset is drawn first, then the drift).

    Returns:
        ``(t, T_world_base, docking_offset)``: times, shape (n,), seconds; poses of the base in the
        world, shape (n, 4, 4), metres; offset of ``dock`` in ``dock_nominal``, shape (6,), metres
        and radians (zeros for NONE).

    Raises:
        DriftConfigError: If an argument is invalid.
    """
    duration = _scalar("duration_s", duration_s)
    dt = _scalar("dt_s", dt_s, positive=True)
    n = math.floor(duration / dt * (1.0 + 1e-12)) + 1  # slack: 0.3 / 0.1 is 2.999...
    motion = BaseMotion(T_world_dock_nominal, envelope, params, dt, rng)
    T = np.concatenate([motion.T_world_base[None], motion.sample(n - 1)])
    return np.arange(n) * dt, T, motion.docking_offset


class BaseTrajectoryRecorder:
    """Collects ``(t, T_world_base)`` once per control step and hands back arrays for scoring.

    Args:
        capacity: Initial number of rows reserved; storage doubles as needed.
    """

    def __init__(self, capacity: int = 1024) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, Integral) or capacity < 1:
            raise DriftConfigError(f"capacity: expected an integer >= 1, got {capacity!r}")
        self._t = np.empty(int(capacity))
        self._T = np.empty((int(capacity), 4, 4))
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def append(self, t_s: float, T_world_base: np.ndarray) -> None:
        """Record one sample.

        Args:
            t_s: Time, seconds; must be greater than the previous one.
            T_world_base: Pose of the base in the world, shape (4, 4), metres.

        Raises:
            DriftConfigError: If the time does not increase or the pose is mis-shaped or not finite.
        """
        if isinstance(t_s, bool) or not isinstance(t_s, Real) or not math.isfinite(t_s):
            raise DriftConfigError(f"t_s: expected a finite real number, got {t_s!r}")
        t = float(t_s)
        T = _finite_array("T_world_base", T_world_base, (4, 4))
        if T.shape != (4, 4):
            raise DriftConfigError(f"T_world_base: expected shape (4, 4), got {T.shape}")
        if self._n and t <= self._t[self._n - 1]:
            raise DriftConfigError(
                f"t_s: expected a time after the last one ({self._t[self._n - 1]}), got {t}"
            )
        if self._n == self._t.shape[0]:
            self._t = np.concatenate([self._t, np.empty_like(self._t)])
            self._T = np.concatenate([self._T, np.empty_like(self._T)])
        self._t[self._n] = t
        self._T[self._n] = T
        self._n += 1

    @property
    def t_s(self) -> np.ndarray:
        """Recorded times, shape (n,), seconds (a copy)."""
        return self._t[: self._n].copy()

    @property
    def T_world_base(self) -> np.ndarray:
        """Recorded poses of the base in the world, shape (n, 4, 4), metres (a copy)."""
        return self._T[: self._n].copy()

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t_s, T_world_base)``: shapes (n,) seconds and (n, 4, 4) metres (copies)."""
        return self.t_s, self.T_world_base

    def offsets(self, T_world_dock_nominal: np.ndarray) -> np.ndarray:
        """Recorded base poses as offsets from the nominal docked pose.

        Args:
            T_world_dock_nominal: Nominal docked pose of the base in the world, shape (4, 4),
                metres.

        Returns:
            Offsets of ``base`` in ``dock_nominal``, shape (n, 6), metres and radians.
        """
        T_nominal = _rigid("T_world_dock_nominal", T_world_dock_nominal)
        return transform_to_offset(np.linalg.inv(T_nominal) @ self._T[: self._n])
