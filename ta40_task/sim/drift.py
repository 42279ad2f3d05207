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
import math
from numbers import Integral, Real

import numpy as np
from scipy.signal import lfilter

from ta40_task.errors import TA40Error
from ta40_task.kinematics.se3 import (
    OFFSET_DIM,
    as_finite,
    offset_to_transform,
    transform_to_offset,
)
from ta40_task.tasks.docking import DockingEnvelope, check_generator, check_real, check_reals

BLOCK_STEPS = 4096
"""Steps of random numbers ``DriftProcess`` generates at a time. ``step()`` and ``sample()`` read
the same blocks, which is what makes them agree bitwise; changing it changes what a seed gives."""

_RIGID_TOL = 1e-9


class DriftConfigError(TA40Error, ValueError):
    """A base-motion parameter or argument (envelope, drift, time step, array) is invalid."""


# --- validation helpers ----------------------------------------------------------------------


def _scalar(name: str, value: object, *, positive: bool = False) -> float:
    return check_real(name, value, positive=positive, error=DriftConfigError)


def _axes(name: str, value: object, n: int, *, positive: bool = False) -> tuple[float, ...]:
    return check_reals(name, value, n, positive=positive, error=DriftConfigError)


def _check_rng(rng: object) -> np.random.Generator:
    return check_generator(rng, DriftConfigError)


def _rigid(name: str, value: object) -> np.ndarray:
    """A (4, 4) rigid transform (orthonormal right-handed R, last row 0 0 0 1), as a copy."""
    T = as_finite(name, value, (4, 4), DriftConfigError)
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
        T = as_finite("T_world_base", T_world_base, (4, 4), DriftConfigError)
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
