"""Gait events, cycle splitting, time normalisation and statistics (no OpenSim here).

A gait cycle of one side runs from a heel strike of that foot to its next heel strike.
Heel strikes come from the vertical ground reaction of a force plate under that foot
(threshold crossing) or, where no plate covers the foot, from heel-marker kinematics
(Zeni et al. 2008: heel strike at the most anterior position of the heel relative to the
pelvis). Each cycle is resampled onto 0–100 % of the cycle so that cycles can be averaged.

References
----------
.. [1] Zeni JA, Richards JG, Higginson JS (2008). Two simple methods for determining gait
   events during treadmill and overground walking using kinematic data. Gait & Posture
   27(4):710–714. doi:10.1016/j.gaitpost.2007.07.007
.. [2] Winter DA (2009). Biomechanics and Motor Control of Human Movement, 4th ed. Wiley.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kneetribo.errors import InputError

#: Standard gravity [m/s^2] (ISO 80000-3), used for body-weight normalisation.
STANDARD_GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True)
class ContactPhases:
    """Intervals in which a foot loads a plate.

    Attributes
    ----------
    on_s, off_s : ndarray
        Start (heel strike) and end (toe off) of each contact [s]; ``off_s`` is NaN when the
        contact is still going on at the end of the record. ``on_s`` is NaN when the record
        starts in contact (that start is not a heel strike).
    """

    on_s: np.ndarray
    off_s: np.ndarray


def _crossing_time(time_s: np.ndarray, signal: np.ndarray, i: int, level: float) -> float:
    """Time where ``signal`` crosses ``level`` between samples i and i+1 (linear)."""
    s0, s1 = signal[i], signal[i + 1]
    if s1 == s0:
        return float(time_s[i])
    return float(time_s[i] + (level - s0) / (s1 - s0) * (time_s[i + 1] - time_s[i]))


def contact_phases(
    time_s: np.ndarray,
    vertical_force_n: np.ndarray,
    *,
    threshold_n: float = 20.0,
    min_contact_s: float = 0.1,
    min_gap_s: float = 0.05,
) -> ContactPhases:
    """Contact intervals from a force plate's vertical force.

    Parameters
    ----------
    time_s : ndarray, shape (n,)
        Sample times [s], strictly increasing.
    vertical_force_n : ndarray, shape (n,)
        Vertical ground reaction force [N] (upward positive; NaN treated as 0).
    threshold_n : float
        Contact while the force exceeds this level [N]. 20 N is a common choice, above plate
        noise and far below body weight (e.g. Zeni et al. 2008 used force-plate events at
        ~20 N as their reference).
    min_contact_s : float
        Contacts shorter than this are spurious (a swinging foot brushing the plate) [s].
    min_gap_s : float
        Gaps shorter than this within a contact are chatter around the threshold and are
        bridged [s]; DM's plates chatter for a few milliseconds at heel strike and toe off.

    Returns
    -------
    ContactPhases
        Onsets/offsets at the interpolated threshold crossings.
    """
    time_s = np.asarray(time_s, dtype=float)
    force = np.nan_to_num(np.asarray(vertical_force_n, dtype=float), nan=0.0)
    if time_s.shape != force.shape or time_s.ndim != 1:
        raise ValueError("time_s and vertical_force_n must be 1-D arrays of equal length")
    above = force > threshold_n
    if not np.any(above):
        return ContactPhases(np.array([]), np.array([]))
    change = np.flatnonzero(np.diff(above.astype(np.int8)))
    # Raw intervals as (on, off) times; NaN marks an edge of the record.
    ons: list[float] = []
    offs: list[float] = []
    if above[0]:
        ons.append(np.nan)
    for i in change:
        t = _crossing_time(time_s, force, int(i), threshold_n)
        if above[i + 1]:
            ons.append(t)
        else:
            offs.append(t)
    if above[-1]:
        offs.append(np.nan)
    # Bridge short gaps.
    merged_on = [ons[0]]
    merged_off: list[float] = []
    for k in range(1, len(ons)):
        if np.isfinite(offs[k - 1]) and ons[k] - offs[k - 1] < min_gap_s:
            continue
        merged_off.append(offs[k - 1])
        merged_on.append(ons[k])
    merged_off.append(offs[-1])
    on = np.asarray(merged_on)
    off = np.asarray(merged_off)
    start = np.where(np.isnan(on), time_s[0], on)
    stop = np.where(np.isnan(off), time_s[-1], off)
    # An interval cut by the record's edge is kept whatever its length: it is real contact.
    keep = (stop - start >= min_contact_s) | np.isnan(on) | np.isnan(off)
    return ContactPhases(on[keep], off[keep])


def heel_strikes_from_force(
    time_s: np.ndarray, vertical_force_n: np.ndarray, **kwargs: float
) -> np.ndarray:
    """Heel-strike times [s] from one plate's vertical force (see :func:`contact_phases`)."""
    phases = contact_phases(time_s, vertical_force_n, **kwargs)
    return phases.on_s[np.isfinite(phases.on_s)]


def progression_direction(
    time_s: np.ndarray,
    pelvis_m: np.ndarray,
    heel_m: np.ndarray | None = None,
    *,
    vertical_axis: int = 1,
    min_displacement_m: float = 0.5,
) -> np.ndarray:
    """Unit horizontal direction of walking.

    Overground, it is the direction of the pelvis displacement over the trial. On a treadmill
    (pelvis displacement below ``min_displacement_m``) it is found from a heel marker: the
    horizontal axis along which the heel moves most relative to the pelvis, signed so that
    the heel moves backwards while it is low (in stance the foot travels back with the belt).

    Parameters
    ----------
    time_s : ndarray, shape (n,)
    pelvis_m : ndarray, shape (n, 3)
        A pelvis point (e.g. the mean of the pelvis markers) [m].
    heel_m : ndarray, shape (n, 3), optional
        A heel marker [m], needed on a treadmill.
    vertical_axis : int
        Index of the vertical laboratory axis (1 for OpenSim's y-up).
    min_displacement_m : float
        Below this pelvis displacement the trial is taken as a treadmill trial [m].

    Returns
    -------
    ndarray, shape (3,)
        Unit vector in the horizontal plane.
    """
    pelvis_m = np.asarray(pelvis_m, dtype=float)
    ok = np.all(np.isfinite(pelvis_m), axis=1)
    if np.count_nonzero(ok) < 2:
        raise InputError("cannot find the walking direction: the pelvis markers are missing")
    displacement = pelvis_m[ok][-1] - pelvis_m[ok][0]
    displacement[vertical_axis] = 0.0
    norm = float(np.linalg.norm(displacement))
    if norm >= min_displacement_m:
        return displacement / norm
    if heel_m is None:
        raise InputError(
            "cannot find the walking direction: the pelvis hardly moves (treadmill?) and no "
            "heel marker was given"
        )
    relative = np.asarray(heel_m, dtype=float) - pelvis_m
    good = np.all(np.isfinite(relative), axis=1)
    relative, t = relative[good], np.asarray(time_s, dtype=float)[good]
    horizontal = [k for k in range(3) if k != vertical_axis]
    spans = [np.ptp(relative[:, k]) for k in horizontal]
    axis = horizontal[int(np.argmax(spans))]
    velocity = np.gradient(relative[:, axis], t)
    height = relative[:, vertical_axis]
    low = height <= np.quantile(height, 0.3)
    direction = np.zeros(3)
    direction[axis] = -np.sign(np.mean(velocity[low])) or 1.0
    return direction


def heel_strikes_from_markers(
    time_s: np.ndarray,
    heel_m: np.ndarray,
    pelvis_m: np.ndarray,
    *,
    direction: np.ndarray | None = None,
    vertical_axis: int = 1,
    min_cycle_s: float = 0.6,
) -> np.ndarray:
    """Heel-strike times [s] from the heel marker, after Zeni et al. (2008).

    The heel strike is the instant the heel is most anterior relative to the pelvis, i.e. a
    maximum of ``(heel − pelvis)·direction``. It works on a treadmill and overground; Zeni
    et al. report a mean difference of about 16 ms against force-plate events.

    Parameters
    ----------
    time_s : ndarray, shape (n,)
    heel_m : ndarray, shape (n, 3)
        Heel marker [m]; gaps (NaN) are interpolated linearly.
    pelvis_m : ndarray, shape (n, 3)
        A pelvis point [m] (sacrum, or the mean of the ASIS/PSIS markers).
    direction : ndarray, shape (3,), optional
        Unit walking direction; default :func:`progression_direction`.
    vertical_axis : int
        Index of the vertical axis.
    min_cycle_s : float
        Two heel strikes of one foot are at least this far apart [s] (gait cycles last
        about 1–1.4 s in walking; 0.6 s rules out double peaks).

    Returns
    -------
    ndarray
        Heel-strike times [s], refined to sub-sample precision by a parabola through the
        maximum and its neighbours. Maxima at the first or last sample are not reported
        (the record may cut them).
    """
    from scipy.signal import find_peaks

    time_s = np.asarray(time_s, dtype=float)
    heel_m = np.asarray(heel_m, dtype=float)
    pelvis_m = np.asarray(pelvis_m, dtype=float)
    if direction is None:
        direction = progression_direction(time_s, pelvis_m, heel_m, vertical_axis=vertical_axis)
    relative = (heel_m - pelvis_m) @ np.asarray(direction, dtype=float)
    ok = np.isfinite(relative)
    if np.count_nonzero(ok) < 3:
        return np.array([])
    relative = np.interp(time_s, time_s[ok], relative[ok])
    dt = float(np.median(np.diff(time_s)))
    # Prominence: a real heel strike stands out by several cm from the stance minimum.
    peaks, _ = find_peaks(relative, distance=max(1, int(min_cycle_s / dt)), prominence=0.05)
    strikes = []
    for i in peaks:
        y0, y1, y2 = relative[i - 1], relative[i], relative[i + 1]
        denominator = y0 - 2.0 * y1 + y2
        shift = 0.5 * (y0 - y2) / denominator if denominator != 0 else 0.0
        strikes.append(float(time_s[i] + np.clip(shift, -0.5, 0.5) * dt))
    return np.asarray(strikes)


def merge_heel_strikes(
    kinematic_s: np.ndarray, force_s: np.ndarray, *, tolerance_s: float = 0.15
) -> np.ndarray:
    """Combine kinematic and force-plate heel strikes, preferring the plate's.

    A kinematic event within ``tolerance_s`` of a plate event is replaced by the plate
    event (the plate is the reference measurement); plate events without a kinematic
    partner are added.

    Returns
    -------
    ndarray
        Sorted heel-strike times [s].
    """
    kinematic_s = np.asarray(kinematic_s, dtype=float)
    force_s = np.asarray(force_s, dtype=float)
    merged = list(force_s)
    for t in kinematic_s:
        if force_s.size == 0 or np.min(np.abs(force_s - t)) > tolerance_s:
            merged.append(float(t))
    return np.sort(np.asarray(merged))


def split_cycles(
    heel_strikes_s: np.ndarray, *, max_cycle_s: float = 2.0
) -> list[tuple[float, float]]:
    """Consecutive heel strikes of one foot as (start, end) cycle intervals [s].

    Intervals longer than ``max_cycle_s`` (a missed event, or a pause) are not cycles and
    are skipped.
    """
    strikes = np.sort(np.asarray(heel_strikes_s, dtype=float))
    return [
        (float(a), float(b))
        for a, b in zip(strikes[:-1], strikes[1:], strict=True)
        if 0.0 < b - a <= max_cycle_s
    ]


def percent_cycle(n_points: int = 101) -> np.ndarray:
    """The normalised abscissa, 0 to 100 % of the cycle in ``n_points`` points."""
    return np.linspace(0.0, 100.0, n_points)


def normalise_cycle(
    time_s: np.ndarray,
    values: np.ndarray,
    start_s: float,
    end_s: float,
    *,
    n_points: int = 101,
) -> np.ndarray:
    """Resample values over one cycle onto 0–100 % of the cycle (linear interpolation).

    Parameters
    ----------
    time_s : ndarray, shape (n,)
    values : ndarray, shape (n,) or (n, k)
    start_s, end_s : float
        Cycle boundaries [s]; both must lie within ``time_s`` (a tolerance of half a sample
        is allowed, the end value is then held).
    n_points : int
        Points of the output (101 gives 1 % steps).

    Returns
    -------
    ndarray, shape (n_points,) or (n_points, k)

    Raises
    ------
    InputError
        If the cycle is not covered by the data.
    """
    time_s = np.asarray(time_s, dtype=float)
    values = np.asarray(values, dtype=float)
    if end_s <= start_s:
        raise InputError(f"cycle end {end_s} s is not after its start {start_s} s")
    dt = float(np.median(np.diff(time_s))) if time_s.size > 1 else 0.0
    if start_s < time_s[0] - 0.5 * dt or end_s > time_s[-1] + 0.5 * dt:
        raise InputError(
            f"the cycle {start_s:.3f}–{end_s:.3f} s is not covered by the data "
            f"({time_s[0]:.3f}–{time_s[-1]:.3f} s)"
        )
    target = start_s + (end_s - start_s) * percent_cycle(n_points) / 100.0
    if values.ndim == 1:
        return np.interp(target, time_s, values)
    return np.column_stack(
        [np.interp(target, time_s, values[:, j]) for j in range(values.shape[1])]
    )


def body_weight_n(mass_kg: float, gravity_m_s2: float = STANDARD_GRAVITY_M_S2) -> float:
    """Body weight [N] of a subject of mass ``mass_kg``.

    Raises
    ------
    InputError
        If the mass is not a positive finite number.
    """
    if not np.isfinite(mass_kg) or mass_kg <= 0:
        raise InputError(f"the subject mass must be a positive number of kg, got {mass_kg}")
    return float(mass_kg) * gravity_m_s2


@dataclass(frozen=True)
class StancePeaks:
    """The two stance peaks of a knee-force curve and the mid-stance trough between them.

    Attributes
    ----------
    peak1_index, peak2_index : int
        Index of the highest local maximum in the first / second window (``window1``,
        ``window2`` of :func:`stance_peaks`), else of the window's maximum.
    peak1_clear, peak2_clear : bool
        Whether it is a clear peak: a local maximum of the whole curve (not a window edge
        on a rising or falling flank) that rises above the trough between the two by at
        least the prominence threshold.
    trough_index : int or None
        Index of the minimum between the two peaks (both ends included); ``None`` unless
        both peaks are clear.
    percent : numpy.ndarray
    values : numpy.ndarray
        The curve that was analysed (for the properties below).
    """

    peak1_index: int
    peak2_index: int
    peak1_clear: bool
    peak2_clear: bool
    trough_index: int | None
    percent: np.ndarray
    values: np.ndarray

    @property
    def n_clear_peaks(self) -> int:
        return int(self.peak1_clear) + int(self.peak2_clear)

    def value(self, which: str) -> float | None:
        """``peak1``, ``peak2`` or ``trough``: the value, ``None`` if not clear / defined."""
        i = self.index(which)
        return None if i is None else float(self.values[i])

    def index(self, which: str) -> int | None:
        """``peak1``, ``peak2`` or ``trough``: the index, ``None`` if not clear / defined."""
        if which == "peak1":
            return self.peak1_index if self.peak1_clear else None
        if which == "peak2":
            return self.peak2_index if self.peak2_clear else None
        if which == "trough":
            return self.trough_index
        raise ValueError(f"which must be 'peak1', 'peak2' or 'trough', not {which!r}")

    def as_dict(self) -> dict:
        """JSON-ready: per window its peak (index, percent, value) and ``clear``; the trough
        (``None`` without two clear peaks); ``min_between`` (the minimum between the two
        windows' peaks, whether clear or not: how deep a shoulder's dip is);
        ``n_clear_peaks``."""
        out: dict = {"n_clear_peaks": self.n_clear_peaks}
        for name, i, clear in (("peak1", self.peak1_index, self.peak1_clear),
                               ("peak2", self.peak2_index, self.peak2_clear)):
            out[name] = {"index": int(i), "percent": float(self.percent[i]),
                         "value": float(self.values[i]), "clear": bool(clear)}
        t = self.trough_index
        out["trough"] = None if t is None else {
            "index": int(t), "percent": float(self.percent[t]), "value": float(self.values[t])}
        lo, hi = sorted((self.peak1_index, self.peak2_index))
        j = lo + int(np.argmin(self.values[lo:hi + 1]))
        out["min_between"] = {"index": j, "percent": float(self.percent[j]),
                              "value": float(self.values[j])}
        return out


def stance_peaks(
    percent: np.ndarray,
    values: np.ndarray,
    *,
    window1: tuple[float, float] = (0.0, 35.0),
    window2: tuple[float, float] = (35.0, 65.0),
    min_prominence: float = 0.03,
) -> StancePeaks:
    """First and second stance peak and the mid-stance trough of a knee-force curve.

    - first peak: the highest local maximum of the whole curve (``values[i] >
      values[i - 1]`` and ``>= values[i + 1]``) in ``window1`` (percent of the cycle, both
      ends included), second peak: the same in ``window2`` (start excluded, end included) —
      the windows of the stage-1 summary (``peak_force_bw_first_half`` / ``_second_half``);
      a window without a local maximum (a monotonic flank) gives its maximum, not clear;
    - a window's peak is *clear* when it is a local maximum and it exceeds the trough by at
      least
      ``min_prominence`` × the larger of the two window maxima (a shoulder is not; when
      neither does, the curve has one broad peak, the higher of the two);
    - trough: the minimum between the two peak positions, only when both peaks are clear.

    A cycle with one clear peak (e.g. a force that falls monotonically after the loading
    response) thus has ``n_clear_peaks == 1`` and no trough: no peak is invented.

    Parameters
    ----------
    percent : ndarray, shape (n,)
        Percent of the gait cycle, increasing.
    values : ndarray, shape (n,)
        The curve (e.g. the total knee force); NaN is not allowed.
    window1, window2 : tuple of float
        Windows of the first and second peak [% of the cycle].
    min_prominence : float
        Smallest rise of a peak above the trough, as a fraction of the larger window maximum.

    Raises
    ------
    InputError
        For mismatched shapes, non-finite values, a non-increasing ``percent`` or an empty
        window.
    """
    pc = np.asarray(percent, dtype=float)
    v = np.asarray(values, dtype=float)
    if pc.ndim != 1 or pc.shape != v.shape:
        raise InputError(f"percent {pc.shape} and values {v.shape} must be 1-D of one shape")
    if not (np.all(np.isfinite(pc)) and np.all(np.isfinite(v))):
        raise InputError("percent and values must be finite")
    if np.any(np.diff(pc) <= 0):
        raise InputError("percent must increase strictly")
    if not min_prominence >= 0:
        raise InputError(f"min_prominence must be >= 0, not {min_prominence}")
    w1 = np.flatnonzero((pc >= window1[0]) & (pc <= window1[1]))
    w2 = np.flatnonzero((pc > window2[0]) & (pc <= window2[1]))
    if w1.size == 0 or w2.size == 0:
        raise InputError(f"a peak window holds no samples ({window1}, {window2} %)")
    def local_max(i: int) -> bool:
        left = i == 0 or v[i] > v[i - 1]  # strict: a flat stretch after a fall is no peak
        right = i == v.size - 1 or v[i] >= v[i + 1]
        return bool(left and right)

    def window_peak(w: np.ndarray) -> int:
        candidates = [int(i) for i in w if local_max(int(i))]
        if candidates:  # the highest local maximum in the window
            return max(candidates, key=lambda i: v[i])
        return int(w[np.argmax(v[w])])  # a flank: the window maximum, not a peak

    i1, i2 = window_peak(w1), window_peak(w2)

    lo, hi = min(i1, i2), max(i1, i2)
    between = np.arange(lo, hi + 1)
    j = int(between[np.argmin(v[between])])
    threshold = min_prominence * max(v[i1], v[i2])
    clear1, clear2 = local_max(i1), local_max(i2)
    if clear1 and clear2:  # two local maxima: the lower one may be a shoulder
        clear1 = bool(v[i1] - v[j] >= threshold)
        clear2 = bool(v[i2] - v[j] >= threshold)
        if not (clear1 or clear2):  # a flat top: one broad peak, the higher maximum
            clear1, clear2 = v[i1] >= v[i2], v[i2] > v[i1]
    return StancePeaks(i1, i2, bool(clear1), bool(clear2), j if clear1 and clear2 else None,
                       pc, v)
