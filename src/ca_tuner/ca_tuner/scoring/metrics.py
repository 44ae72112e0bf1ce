"""Step-response and tracking metrics, one module for simulations and bags alike.

All functions take sample times ``t`` [s] that may be non-uniform (bag stamps) but must be
finite and non-decreasing, and evaluate integrals with the trapezoid rule on that grid.

Definitions (``t_s`` = step time, ``y0 = y(t_s)`` linearly interpolated, ``r_f = r[-1]`` the
final reference, ``S = r_f - y0`` the step size, ``e = r - y``; integrals run over
``[t_s, t[-1]]``, with ``e`` linearly interpolated at ``t_s``):

* ``ise_m2s``  = integral of ``e^2`` dt (paper eq 20), [m^2 s];
* ``iae_ms``   = integral of ``|e|`` dt, [m s];
* ``itae_ms2`` = integral of ``(t - t_s) |e|`` dt, [m s^2];
* ``rise_time_s``: time between the first crossings of ``y0 + 0.1 S`` and ``y0 + 0.9 S``
  (linear interpolation between samples); ``inf`` if 90 % is never reached;
* ``settling_time_s``: from ``t_s`` to the last time ``|r_f - y|`` exceeds ``settle_band |S|``
  (interpolated exit of the band); 0 if never outside after ``t_s``; ``inf`` if still outside
  at the last sample;
* ``overshoot_pct``: ``100 * max(0, max((y - y0) / S) - 1)`` over ``t >= t_s`` (sampled);
* ``peak_time_s``: time of that maximum of ``(y - y0) / S`` after ``t_s`` (sampled);
* ``steady_state_error_m``: time-averaged ``|r - y|`` over the last ``ss_window_s`` seconds
  of the record (default: the last 10 % of ``[t_s, t[-1]]``);
* ``effort_v2s`` = integral of ``u^2`` dt [V^2 s] and ``effort_abs_vs`` = integral of ``|u|``
  dt [V s], over the same interval as the error integrals;
* ``saturation_share``: fraction of command *samples* (count, not time) after ``t_s`` that
  are saturated: ``u <= u_min`` or ``u >= u_max`` (``u_limits``), or the given flags.

Undefined values never raise: with ``S == 0`` the rise time, settling time, overshoot and peak
time are NaN; without ``u`` the efforts are NaN; without limits or flags the saturation share is
NaN. Non-finite samples of ``y`` or ``r`` make the error integrals ``inf``.

Examples
--------
>>> import math
>>> import numpy as np
>>> t = np.linspace(0.0, 10.0, 20001)
>>> m = step_metrics(t, np.ones_like(t), 1.0 - np.exp(-t / 0.5))
>>> round(m.rise_time_s / (0.5 * math.log(9.0)), 4), round(m.ise_m2s, 4)
(1.0, 0.25)
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ca_tuner.errors import TunerError
from ca_tuner.records import StepMetrics, TrackingMetrics

__all__ = ['first_crossing', 'step_metrics', 'tracking_metrics']

Array = NDArray[np.float64]


# ------------------------------------------------------------------------------ helpers
def _as_time(t: ArrayLike) -> Array:
    arr = np.asarray(t, dtype=float)
    if arr.ndim != 1 or arr.size < 2:
        msg = f't must be 1-D with at least 2 samples, got shape {arr.shape!r}'
        raise TunerError(msg)
    if not np.all(np.isfinite(arr)):
        msg = f't must be finite, got {arr!r}'
        raise TunerError(msg)
    dt = np.diff(arr)
    if np.any(dt < 0.0):
        i = int(np.argmax(dt < 0.0))
        msg = (f't must be non-decreasing, got t[{i}]={float(arr[i])!r} > '
               f't[{i + 1}]={float(arr[i + 1])!r}')
        raise TunerError(msg)
    if not arr[-1] > arr[0]:
        msg = f't must span a positive duration, got {float(arr[0])!r}..{float(arr[-1])!r}'
        raise TunerError(msg)
    return arr


def _as_signal(name: str, x: ArrayLike, n: int) -> Array:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as err:
        msg = f'{name} must be numeric, got {x!r}'
        raise TunerError(msg) from err
    if arr.shape != (n,):
        msg = f'{name} must have the shape of t ({n},), got {arr.shape!r}'
        raise TunerError(msg)
    return arr


def _trapz(t: Array, f: Array) -> float:
    if t.size < 2:
        return 0.0
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))


def _integral(t: Array, f: Array) -> float:
    """Trapezoid integral; ``inf`` if any sample is non-finite."""
    if not np.all(np.isfinite(f)):
        return math.inf
    return _trapz(t, f)


def _from(t: Array, x: Array, t0: float) -> tuple[Array, Array]:
    """Samples of x on [t0, t[-1]], starting with x linearly interpolated at t0."""
    k = int(np.searchsorted(t, t0, side='right'))
    x0 = float(np.interp(t0, t, x)) if k > 0 else float(x[0])
    if k > 0 and t[k - 1] == t0:
        x0 = float(x[k - 1])
    return np.concatenate([[t0], t[k:]]), np.concatenate([[x0], x[k:]])


def first_crossing(t: Array, z: Array, level: float) -> float:
    """First time [s] the samples ``z`` reach ``level`` from below (interpolated between
    samples; ``t[0]`` if already there; inf if never)."""
    hit = np.nonzero(z >= level)[0]
    if hit.size == 0:
        return math.inf
    i = int(hit[0])
    if i == 0:
        return float(t[0])
    z0, z1 = z[i - 1], z[i]
    frac = (level - z0) / (z1 - z0) if z1 != z0 else 1.0
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


# ------------------------------------------------------------------------------ metrics
def step_metrics(
    t: ArrayLike,
    r: ArrayLike,
    y: ArrayLike,
    u: ArrayLike | None = None,
    *,
    step_time: float | None = None,
    u_limits: tuple[float, float] | None = None,
    saturated: ArrayLike | None = None,
    settle_band: float = 0.02,
    ss_window_s: float | None = None,
) -> StepMetrics:
    """Metrics of a single step response.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s], finite, non-decreasing, non-uniform allowed.
    r, y : array_like, shape (N,)
        Reference and output positions [m].
    u : array_like, shape (N,), optional
        Command [V] (for the efforts and the saturation share).
    step_time : float, optional
        Step time [s]; default: the first sample where ``r`` differs from ``r[0]``, or
        ``t[0]`` if ``r`` is constant (the reference was applied at the start).
    u_limits : (float, float), optional
        ``(u_min, u_max)`` [V]; a sample is saturated if ``u <= u_min`` or ``u >= u_max``.
    saturated : array_like of bool, shape (N,), optional
        Saturation flags (e.g. from the controller's ``cmd_unsat != u``); overrides
        ``u_limits``.
    settle_band : float
        Settling band as a fraction of ``|S|``, in (0, 1); default 2 %.
    ss_window_s : float, optional
        Length [s] of the final window for the steady-state error, > 0 (clipped to the
        record); default 10 % of ``t[-1] - step_time``.

    Returns
    -------
    StepMetrics

    Raises
    ------
    TunerError
        Bad shapes, non-monotone or non-finite ``t``, bad options.
    """
    tt = _as_time(t)
    n = tt.size
    rr = _as_signal('r', r, n)
    yy = _as_signal('y', y, n)
    uu = None if u is None else _as_signal('u', u, n)
    band = float(settle_band)
    if not 0.0 < band < 1.0:
        msg = f'settle_band must be in (0, 1), got {settle_band!r}'
        raise TunerError(msg)
    if step_time is None:
        changed = np.nonzero(rr != rr[0])[0]
        ts = float(tt[changed[0]]) if changed.size else float(tt[0])
    else:
        ts = float(step_time)
        if not tt[0] <= ts < tt[-1]:
            msg = f'step_time must be in [{float(tt[0])!r}, {float(tt[-1])!r}), got {step_time!r}'
            raise TunerError(msg)
    span = float(tt[-1] - ts)
    if ss_window_s is None:
        window = 0.1 * span
    else:
        window = float(ss_window_s)
        if not (math.isfinite(window) and window > 0.0):
            msg = f'ss_window_s must be a positive number, got {ss_window_s!r}'
            raise TunerError(msg)
        window = min(window, span)
    sat_flags = None
    if saturated is not None:
        sat_flags = np.asarray(saturated)
        if sat_flags.shape != (n,):
            msg = f'saturated must have the shape of t ({n},), got {sat_flags.shape!r}'
            raise TunerError(msg)
        sat_flags = sat_flags.astype(bool)
    elif u_limits is not None:
        try:
            u_min, u_max = (float(v) for v in u_limits)
        except (TypeError, ValueError) as err:
            msg = f'u_limits must be (u_min, u_max), got {u_limits!r}'
            raise TunerError(msg) from err
        if not u_min < u_max:
            msg = f'u_limits needs u_min < u_max, got {u_limits!r}'
            raise TunerError(msg)
        if uu is not None:
            sat_flags = (uu <= u_min) | (uu >= u_max)

    # Post-step samples, starting exactly at ts.
    tp, yp = _from(tt, yy, ts)
    _, rp = _from(tt, rr, ts)
    ep = rp - yp
    y0 = float(yp[0])
    r_f = float(rr[-1])
    size = r_f - y0

    ise = _integral(tp, ep * ep)
    iae = _integral(tp, np.abs(ep))
    itae = _integral(tp, (tp - ts) * np.abs(ep))

    if size != 0.0 and math.isfinite(size):
        z = (yp - y0) / size
        t10 = first_crossing(tp, z, 0.1)
        t90 = first_crossing(tp, z, 0.9)
        rise = t90 - t10 if math.isfinite(t90) else math.inf
        dev = np.abs(r_f - yp)
        limit = band * abs(size)
        outside = np.nonzero(~(dev <= limit))[0]  # NaN counts as outside
        if outside.size == 0:
            settle = 0.0
        elif outside[-1] == tp.size - 1:
            settle = math.inf
        else:
            k = int(outside[-1])
            d0, d1 = dev[k], dev[k + 1]
            frac = (d0 - limit) / (d0 - d1) if math.isfinite(d0) and d0 != d1 else 1.0
            settle = float(tp[k] + frac * (tp[k + 1] - tp[k]) - ts)
        if np.any(np.isfinite(z)):
            i_peak = int(np.nanargmax(z))
            overshoot = 100.0 * max(0.0, float(z[i_peak]) - 1.0)
            peak_time = float(tp[i_peak] - ts)
        else:
            overshoot = peak_time = math.nan
    else:
        rise = settle = overshoot = peak_time = math.nan

    t_w = float(tt[-1]) - window
    tw, ew = _from(tt, np.abs(rr - yy), t_w)
    if window > 0.0 and tw.size >= 2:
        sse = _trapz(tw, ew) / window if np.all(np.isfinite(ew)) else math.inf
    else:
        sse = float(abs(rr[-1] - yy[-1]))

    if uu is not None:
        _, up = _from(tt, uu, ts)
        effort2 = _integral(tp, up * up)
        effort1 = _integral(tp, np.abs(up))
    else:
        effort2 = effort1 = math.nan
    if sat_flags is not None:
        k0 = int(np.searchsorted(tt, ts, side='left'))
        share = float(np.mean(sat_flags[k0:]))
    else:
        share = math.nan

    return StepMetrics(
        ise_m2s=ise, iae_ms=iae, itae_ms2=itae, rise_time_s=float(rise),
        settling_time_s=float(settle), overshoot_pct=float(overshoot),
        peak_time_s=float(peak_time), steady_state_error_m=float(sse),
        effort_v2s=effort2, effort_abs_vs=effort1, saturation_share=share,
        step_time_s=ts, step_size_m=float(size),
    )


def tracking_metrics(t: ArrayLike, r: ArrayLike, y: ArrayLike) -> TrackingMetrics:
    """RMS (time-weighted, trapezoid) and peak of the tracking error ``|r - y|`` [m].

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s], finite, non-decreasing, non-uniform allowed.
    r, y : array_like, shape (N,)
        Reference and output [m].

    Returns
    -------
    TrackingMetrics
        ``(rms_m, peak_m)``; both ``inf`` if any error sample is non-finite.

    Raises
    ------
    TunerError
        Bad shapes, non-monotone or non-finite ``t``.
    """
    tt = _as_time(t)
    e = _as_signal('r', r, tt.size) - _as_signal('y', y, tt.size)
    if not np.all(np.isfinite(e)):
        return TrackingMetrics(math.inf, math.inf)
    rms = math.sqrt(_trapz(tt, e * e) / float(tt[-1] - tt[0]))
    return TrackingMetrics(rms, float(np.max(np.abs(e))))
