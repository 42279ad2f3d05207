"""The sea state as the controller sees it: how fast the vehicle's gusts carry the working point,
from its own fixes.

The controller has no current meter: what it has is the base estimate over time. Station
keeping moves the base slowly, a few millimetres a second; a current gust carries it at tens of
millimetres a second for a few seconds. What an engagement must survive is that speed: the
tool's float takes up what the arm's float follower has not yet followed, and the follower's
lag grows with the speed it follows (``FloatFollowConfig``).

The speed of the working point between consecutive fixes (as the base sees it) is taken as a
series; a gust is a run of it above the calm level, and gusts are told apart by the time between
runs. The sea's gust speed is the median peak once a few gusts are seen (robust to one gust that
overlapped another, and to one bad fix), and the fastest before: a median of one or two peaks,
some of them read from fixes thinned by the gust itself, says too little. Every good
localisation counts, the ones the innovation gate turned away too (a gust that outruns the gate
is precisely what must be seen).
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class SeaState:
    """What the fixes say of the sea.

    Attributes:
        observed_s: Time spanned by the observations the estimate uses, seconds.
        gusts: Whole gusts seen (runs of the working point's speed above the calm level that
            began and ended within the observations).
        gust_speed_m_s: The median peak speed of the whole gusts seen, m/s, or the fastest while
            fewer than ``min_gusts`` are; 0 without one.
        current_m_s: The peak speed so far of a gust still going on at the last observation,
            m/s; 0 if none is.
        peak_speed_m_s: The fastest the working point moved between two fixes, m/s.
        n: Observations used.
    """

    observed_s: float
    gusts: int
    gust_speed_m_s: float
    current_m_s: float
    peak_speed_m_s: float
    n: int

    @classmethod
    def unobserved(cls) -> SeaState:
        """Nothing seen yet."""
        return cls(0.0, 0, 0.0, 0.0, 0.0, 0)


def sea_state(
    t_s: np.ndarray,
    p_base: np.ndarray,
    now_s: float,
    memory_s: float,
    calm_m_s: float,
    max_gap_s: float,
    separation_s: float,
    min_gusts: int,
) -> SeaState:
    """The sea state from the working point's positions over time.

    Args:
        t_s: Capture times of the observations, shape (n,), seconds, ascending.
        p_base: Where each put the working point in the base frame, shape (n, 3), metres.
        now_s: The time now, seconds.
        memory_s: Observations older than this are forgotten (the sea changes).
        calm_m_s: Speeds up to this are station keeping (and fix noise), m/s.
        max_gap_s: Consecutive observations further apart than this give no speed (a gust's
            peak would be averaged away).
        separation_s: Speeds above calm less than this apart in time are one gust.
        min_gusts: Whole gusts needed for their median; with fewer, the fastest is taken.

    Returns:
        The estimate (``SeaState.unobserved`` without two observations).
    """
    t = np.asarray(t_s, dtype=float).reshape(-1)
    p = np.asarray(p_base, dtype=float).reshape(-1, 3)
    keep = t >= now_s - memory_s
    t, p = t[keep], p[keep]
    if len(t) < 2:
        return dataclasses.replace(SeaState.unobserved(), n=len(t))
    dt = np.diff(t)
    usable = (dt > 1e-6) & (dt <= max_gap_s)
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.where(usable, dt, 1.0)
    speed = np.where(usable, speed, 0.0)
    t_mid = 0.5 * (t[1:] + t[:-1])
    # A gust: a run of speeds above calm, runs less than ``separation_s`` apart joined (a
    # pulse's rising and falling halves, with its turn between them). [first s, last s, peak]
    runs: list[list[float]] = []
    for k in np.flatnonzero(speed > calm_m_s):
        if runs and t_mid[k] - runs[-1][1] <= separation_s:
            runs[-1][1:] = [t_mid[k], max(runs[-1][2], float(speed[k]))]
        else:
            runs.append([t_mid[k], t_mid[k], float(speed[k])])
    # A gust cut by the start of the observations, or still going on, is not whole: its peak
    # so far would pull the median down.
    start_s, end_s = t_mid[0], t_mid[-1]
    going = bool(runs) and end_s - runs[-1][1] <= separation_s
    whole = [r[2] for r in (runs[:-1] if going else runs) if r[0] - start_s > separation_s]
    gust = 0.0
    if whole:
        gust = float(np.median(whole) if len(whole) >= min_gusts else max(whole))
    current = runs[-1][2] if going else 0.0
    return SeaState(float(t[-1] - t[0]), len(whole), gust, current, float(speed.max()), len(t))
