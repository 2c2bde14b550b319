"""
First-order lag of a sampled tension series, exact for piecewise-linear input.

The effect ``viscoelastic_lag`` (model.effects): a silicone arm creeps, so its shape follows
``T_arm``, a first-order lag of the tension that reaches it, per tendon,

    tau dT_arm/dt = T - T_arm,

and the arm's equilibrium (the seed paper's model, eqs. (1)-(36)) is solved under ``T_arm``
in place of ``T``. Between two samples the measured tension is taken as linear, as
``analysis.recording.tensions_at`` interpolates it (a first-order hold). Over a step
h = t[k+1] - t[k] with slope s = (T[k+1] - T[k]) / h the lag is then solved exactly:

    T_arm(t) = T(t) - tau s + (T_arm[k] - T[k] + tau s) exp(-(t - t[k]) / tau),

so with a = exp(-h / tau) and b = tau (1 - a) / h

    T_arm[k+1] = a T_arm[k] + (1 - b) T[k+1] + (b - a) T[k].

No step size enters but the samples' own, so the result does not depend on the sample rate:
two samplings of one piecewise-linear signal that both hold its corners give the same
``T_arm`` at their common stamps. A jump between two samples at one stamp (h = 0) leaves
``T_arm`` where it was (a = b = 1). The arm starts at rest under the first sample,
``T_arm[0] = T[0]``. ``tau = 0`` returns the series itself (no lag, nothing computed).
"""
import hashlib

import numba
import numpy as np

CACHE_SIZE = 8      # lagged series kept (discovery predicts one recording at many values)
_CACHE = {}


def lag_coefficients(tau, stamps):
    """Return (a, b) of the exact first-order-hold step between consecutive ``stamps``."""
    h = np.diff(np.asarray(stamps, dtype=float))
    if np.any(h < 0):
        raise ValueError('viscoelastic_lag: the tension stamps must be sorted')
    x = h / tau
    one_minus_a = -np.expm1(-x)                   # 1 - exp(-h / tau), accurate for small h
    a = 1.0 - one_minus_a
    with np.errstate(divide='ignore', invalid='ignore'):
        b = np.where(x > 0, one_minus_a / np.where(x > 0, x, 1.0), 1.0)
    return a, b


def first_order_lag(tau, stamps, tensions):
    """
    Return ``T_arm`` (m, tendons) of ``tensions`` (m, tendons) at ``stamps`` (m,), lag ``tau``.

    The hook of ``viscoelastic_lag`` (kind ``history``): see the module docstring. The
    result is cached by ``tau`` and the arrays' contents, and is read-only.
    """
    tau = float(tau)
    if not np.isfinite(tau) or tau < 0:
        raise ValueError(f'viscoelastic_lag: tau_s must be a finite number >= 0, got {tau!r}')
    if tau == 0.0:
        return tensions
    stamps = np.ascontiguousarray(stamps, dtype=float)
    series = np.ascontiguousarray(tensions, dtype=float)
    if series.shape[:1] != stamps.shape:
        raise ValueError(f'viscoelastic_lag: {stamps.size} stamps for tensions of shape '
                         f'{series.shape}')
    digest = hashlib.blake2b(stamps.tobytes(), digest_size=16)
    digest.update(series.tobytes())
    digest.update(repr(series.shape).encode())
    key = (tau, digest.hexdigest())
    cached = _CACHE.pop(key, None)
    if cached is None:
        cached = _filter(tau, stamps, series)
        cached.flags.writeable = False
        while len(_CACHE) >= CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = cached            # the most recent last
    return cached


def _filter(tau, stamps, series):
    out = np.empty_like(series)
    if not series.shape[0]:
        return out
    a, b = lag_coefficients(tau, stamps)
    columns = np.ascontiguousarray(series.reshape(series.shape[0], -1))
    flat = out.reshape(series.shape[0], -1)
    _recurrence(a, 1.0 - b, b - a, columns, flat)
    return out


@numba.njit(cache=True)
def _recurrence(decay, weight_new, weight_old, u, out):
    """T_arm[k+1] = a T_arm[k] + (1 - b) T[k+1] + (b - a) T[k], column by column (in place)."""
    for j in range(u.shape[1]):
        y = u[0, j]
        out[0, j] = y
        for k in range(decay.shape[0]):
            y = decay[k] * y + weight_new[k] * u[k + 1, j] + weight_old[k] * u[k, j]
            out[k + 1, j] = y
