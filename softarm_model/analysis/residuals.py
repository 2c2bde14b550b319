"""
Residual analysis: the noise floor of a recording and tests of its residual for structure.

Arrays in, dicts out (no ROS, no files). A residual is the measured minus the predicted
tracker position (x, y, z) [m] at tracker stamps. Static holds give the noise floor: the
within-hold scatter of the residual, after removing a linear trend in each hold, holds both
the tracker noise and the prediction noise that noisy measured tensions cause (errors in
variables), so nothing about the sensors is assumed. Each structure test returns an
amplitude in metres (the RMS of the structure it finds, noise removed), a z-score and the
flag ``structure`` (material and significant).
"""
from dataclasses import dataclass

import numpy as np
from scipy import stats

# A structure is claimed when it is both significant and material.
STRUCTURE_Z = 4.0               # one-sided, about 3e-5; a dozen tests stay below 1e-3
STRUCTURE_M = 0.25e-3           # smallest material systematic amplitude [m]
STRUCTURE_FLOOR_FRACTION = 0.25  # ... or this fraction of the noise floor, if larger
STRUCTURE_RAD = 0.01            # smallest material orientation structure [rad]


@dataclass(frozen=True)
class Samples:
    """The tracker samples under analysis and what is known about each of them."""

    stamps: np.ndarray      # (n,) tracker stamps [s]
    drive: np.ndarray       # (n,) bending drive T1 - T2 of the measured tensions [N]
    loading: np.ndarray     # (n,) bool: the dominant tendon is being pulled in
    angle: np.ndarray       # (n,) predicted tip angle [rad]
    velocity: np.ndarray    # (n, 2) predicted sensor velocity, smoothed [m/s]
    hold: np.ndarray        # (n,) index of the static hold holding the sample, or -1
    unit: np.ndarray        # (n,) hold index of the hold and the ramp before it
    segment: np.ndarray     # (n,) contiguous runs of hold / ramp samples, numbered in order
    n_holds: int

    @property
    def size(self):
        """Return the number of samples."""
        return int(self.stamps.size)


def describe_samples(stamps, tensions, directions, angle, sensor, hold_index):
    """
    Build ``Samples`` from baseline prediction inputs and outputs at the analysed stamps.

    ``hold_index`` lists, per static hold, the positions (into ``stamps``) of its samples.
    """
    stamps = np.asarray(stamps, dtype=float)
    n = stamps.size
    hold = np.full(n, -1)
    ends = []
    for h, idx in enumerate(hold_index):
        hold[idx] = h
        ends.append(stamps[idx].max() if len(idx) else -np.inf)
    if ends:
        # Each sample belongs to the first hold that ends at or after it (a ramp joins the
        # hold it leads to); samples after the last hold join the last hold.
        unit = np.minimum(np.searchsorted(np.maximum.accumulate(ends), stamps), len(ends) - 1)
    else:
        unit = _chunks(stamps, 1.0)
    segment = np.concatenate([[0], np.cumsum(np.diff(hold) != 0)]) if n else np.zeros(0, int)
    dominant = np.argmax(tensions, axis=1) if n else np.zeros(0, int)
    loading = directions[np.arange(n), dominant] > 0
    return Samples(stamps=stamps, drive=tensions[:, 0] - tensions[:, 1], loading=loading,
                   angle=np.asarray(angle, dtype=float),
                   velocity=_velocity(stamps, np.asarray(sensor, dtype=float)[:, :2]),
                   hold=hold, unit=unit.astype(int), segment=segment.astype(int),
                   n_holds=len(hold_index))


def _chunks(stamps, length_s):
    """Label consecutive chunks of ``length_s`` seconds (units when there are no holds)."""
    if not stamps.size:
        return np.zeros(0, int)
    return np.floor((stamps - stamps[0]) / length_s).astype(int)


def _velocity(stamps, positions, window_s=0.2):
    """Velocity of ``positions`` smoothed over ``window_s`` (noisy predictions jitter)."""
    n = stamps.size
    if n < 3:
        return np.zeros((n, 2))
    dt = float(np.median(np.diff(stamps))) or 1.0
    width = max(1, int(round(window_s / dt)))
    kernel = np.ones(width) / width
    out = np.empty((n, 2))
    for a in range(2):
        padded = np.pad(positions[:, a], width, mode='edge')
        smooth = np.convolve(padded, kernel, mode='same')[width:-width]
        out[:, a] = np.gradient(smooth, stamps)
    return out


def hold_means(values, samples):
    """Return the mean of ``values`` (n, k) over each hold and the sample count per hold."""
    values = np.asarray(values, dtype=float).reshape(samples.size, -1)
    inside = samples.hold >= 0
    counts = np.bincount(samples.hold[inside], minlength=samples.n_holds)
    sums = np.stack([np.bincount(samples.hold[inside], values[inside, a],
                                 minlength=samples.n_holds) for a in range(values.shape[1])],
                    axis=-1)
    with np.errstate(invalid='ignore', divide='ignore'):
        return sums / counts[:, None], counts


def _hold_feature(values, samples):
    return hold_means(values, samples)[0][:, 0]


def noise_floor(residual, samples, phi_residual=None, assumed_m=None):
    """
    Estimate the measurement noise of the residual from the data itself.

    Per axis, the pooled scatter about a straight line in time within each static hold
    (holds of at least 4 samples); without holds, from the high-frequency content (second
    differences, ``high_frequency_noise``). ``assumed_m`` (per-axis sigma) is used only
    when neither is possible.
    Returns sigma per axis [m], the floor (the 3-D RMSE a perfect model would have), the
    method, the degrees of freedom, and the same for the orientation [rad].
    """
    residual = np.asarray(residual, dtype=float)
    out = _scatter(residual, samples)
    if out is None:
        out = _differences(residual, samples)
    if out is None:
        if assumed_m is None:
            return {'method': 'unknown', 'sigma_m': None, 'floor_m': None, 'dof': 0,
                    'sigma_rad': None,
                    'note': 'no replicate samples (static holds or a dense stream): the '
                            'noise floor cannot be estimated from the data'}
        sigma = np.full(3, float(assumed_m))
        if np.all(residual[:, 2] == 0.0):
            sigma[2] = 0.0        # a planar tracker records z = 0 exactly
        out = {'method': 'assumed', 'sigma_m': sigma, 'dof': 0}
    out['floor_m'] = float(np.sqrt(np.sum(np.square(out['sigma_m']))))
    out['sigma_m'] = [float(s) for s in out['sigma_m']]
    out['sigma_rad'] = None
    if phi_residual is not None and np.isfinite(phi_residual).any():
        phi = _scatter(np.asarray(phi_residual, dtype=float)[:, None], samples)
        if phi is None:
            phi = _differences(np.asarray(phi_residual, dtype=float)[:, None], samples)
        if phi is not None:
            out['sigma_rad'] = float(phi['sigma_m'][0])
    return out


def _hold_rows(values, samples, min_samples):
    """Yield (rows, centred stamps) of each hold with ``min_samples`` finite rows or more."""
    for h in range(samples.n_holds):
        idx = np.flatnonzero(samples.hold == h)
        idx = idx[np.isfinite(values[idx]).all(axis=1)]
        if idx.size >= min_samples:
            yield idx, samples.stamps[idx] - samples.stamps[idx].mean()


def _scatter(values, samples, min_samples=4, min_dof=10):
    ss = np.zeros(values.shape[1])
    dof = 0
    for idx, t in _hold_rows(values, samples, min_samples):
        design = np.stack([np.ones_like(t), t], axis=1)
        coef, *_ = np.linalg.lstsq(design, values[idx], rcond=None)
        ss += np.sum((values[idx] - design @ coef) ** 2, axis=0)
        dof += idx.size - 2
    if dof < min_dof:
        return None
    return {'method': 'within-hold scatter', 'sigma_m': np.sqrt(ss / dof), 'dof': int(dof)}


def _differences(values, samples, min_dof=10):
    """
    Noise from the high-frequency content: second differences of successive samples.

    For white noise r[i+1] - 2 r[i] + r[i-1] has variance 6 sigma^2, while a residual that
    changes smoothly (a model error on a moving arm, at any constant rate) contributes
    almost nothing at the tracker rate. Triples straddle no hold/ramp boundary and no gap
    (dropout) longer than 3 median intervals.
    """
    if samples.size < 3:
        return None
    same = (np.diff(samples.segment) == 0)
    dt = np.diff(samples.stamps)
    same &= dt < 3.0 * np.median(dt)
    ok = same[1:] & same[:-1]
    second = (values[2:] - 2.0 * values[1:-1] + values[:-2])[ok]
    second = second[np.isfinite(second).all(axis=1)]
    if second.shape[0] < min_dof:
        return None
    return {'method': 'high-frequency content (second differences)',
            'sigma_m': np.sqrt(np.mean(second ** 2, 0) / 6), 'dof': int(second.shape[0])}


def high_frequency_noise(residual, samples):
    """Return the noise estimate from second differences alone (no holds needed)."""
    out = _differences(np.asarray(residual, dtype=float), samples)
    if out is not None:
        out['floor_m'] = float(np.sqrt(np.sum(np.square(out['sigma_m']))))
        out['sigma_m'] = [float(v) for v in out['sigma_m']]
    return out


def material_m(floor_m):
    """Return the smallest systematic amplitude [m] that counts as material."""
    return max(STRUCTURE_M, STRUCTURE_FLOOR_FRACTION * (floor_m or 0.0))


def _z_from_p(p):
    return float(stats.norm.isf(min(max(p, 1e-300), 1.0)))


def _verdict(entry, threshold, z=STRUCTURE_Z):
    amp, zz = entry.get('amplitude_m'), entry.get('z')
    entry['structure'] = bool(amp is not None and zz is not None and amp >= threshold
                              and zz >= z)
    return entry


def _cluster_mean(values, clusters):
    """Mean of ``values`` and its standard error with clusters (segments) as the unit."""
    values = np.asarray(values, dtype=float)
    ok = np.isfinite(values)
    values, clusters = values[ok], clusters[ok]
    if values.size == 0:
        return np.nan, np.nan
    mean = values.mean()
    sums = np.bincount(clusters, values - mean)
    g = np.count_nonzero(np.bincount(clusters))
    if g < 2:
        return mean, np.nan
    return mean, float(np.sqrt(np.sum(sums ** 2) * g / (g - 1)) / values.size)


def diagnose(residual, samples, noise, phi_residual=None):
    """
    Test a residual (n, 3) for structure; return one dict per diagnostic.

    Each names the physical signature it looks for. Amplitudes are in metres, noise-corrected
    where the noise floor is known; ``z`` is a one-sided significance.
    """
    residual = np.asarray(residual, dtype=float)
    sigma = np.asarray(noise['sigma_m']) if noise.get('sigma_m') is not None else None
    threshold = material_m(noise.get('floor_m'))
    means, counts = hold_means(residual, samples)
    have = counts > 0
    out = {}
    out['hold_means'] = _verdict(_hold_structure(means[have], counts[have], sigma), threshold)
    out['tension'] = _verdict(_tension(means[have], _hold_feature(samples.drive, samples)[have]),
                              threshold)
    loading = _hold_feature(samples.loading, samples)[have]
    out['hysteresis'] = _verdict(_hysteresis(means[have], counts[have],
                                             _hold_feature(samples.drive, samples)[have],
                                             loading, sigma), threshold)
    out['tip_angle'] = _verdict(_tip_angle(residual, samples), threshold)
    out['zero_tension'] = _verdict(_zero_tension(means[have], counts[have],
                                                 _hold_feature(samples.drive, samples)[have],
                                                 sigma), threshold)
    out['asymmetry'] = _verdict(_asymmetry(means[have],
                                           _hold_feature(samples.drive, samples)[have]),
                                threshold)
    out['rate'] = _verdict(_rate(residual, samples), threshold)
    out['time_trend'] = _verdict(_time_trend(residual, samples), threshold)
    out['within_hold_drift'] = _verdict(_within_hold_drift(residual, samples, sigma), threshold)
    out['autocorrelation'] = _verdict(_autocorrelation(residual, samples), threshold)
    out['out_of_plane'] = _verdict(_hold_structure(means[have][:, 2:], counts[have],
                                                   None if sigma is None else sigma[2:]),
                                   threshold)
    out['out_of_plane']['signature'] = 'out-of-plane deviation: no planar effect explains it'
    if phi_residual is not None and np.isfinite(phi_residual).any():
        out['orientation'] = _orientation(np.asarray(phi_residual, dtype=float), samples, noise)
    return out


def _hold_structure(means, counts, sigma):
    """Systematic RMS of hold means above what noise alone leaves in a mean of n samples."""
    entry = {'signature': 'static error at the holds (any static effect)',
             'holds': int(means.shape[0])}
    if means.shape[0] == 0:
        return {**entry, 'testable': False, 'amplitude_m': None, 'z': None}
    raw = np.sum(means ** 2, axis=1)
    entry['rms_m'] = float(np.sqrt(raw.mean()))
    if sigma is None:
        return {**entry, 'testable': True, 'amplitude_m': entry['rms_m'], 'z': None}
    var = np.sum(sigma ** 2)
    excess = raw - var / counts
    entry['amplitude_m'] = float(np.sqrt(max(excess.mean(), 0.0)))
    with np.errstate(divide='ignore', invalid='ignore'):
        chi2 = float(np.nansum(means ** 2 * counts[:, None] / sigma ** 2))
    dof = int(means.shape[0] * np.count_nonzero(sigma > 0))
    entry['chi2_per_dof'] = chi2 / dof if dof else None
    entry['z'] = _z_from_p(stats.chi2.sf(chi2, dof)) if dof else None
    entry['testable'] = True
    return entry


def _tension(means, drive):
    """Dependence of the hold-mean residual (x, y) on the bending drive: a quadratic."""
    entry = {'signature': 'tension-dependent error: stiffness_scale grows with tension, '
                          'tension_offset matters most at low tension, tip_payload with the '
                          'lever arm'}
    h = means.shape[0]
    degree = 2 if h >= 6 else 1
    if h < degree + 3 or np.ptp(drive) <= 0:
        return {**entry, 'testable': False, 'amplitude_m': None, 'z': None}
    x = (drive - drive.mean()) / max(np.ptp(drive), 1e-12)
    design = np.vander(x, degree + 1)
    y = means[:, :2]
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    fitted = design @ coef
    ss1 = float(np.sum((y - fitted) ** 2))
    ss0 = float(np.sum((y - y.mean(axis=0)) ** 2))
    q, dof = 2 * degree, 2 * (h - degree - 1)
    f = ((ss0 - ss1) / q) / max(ss1 / dof, 1e-30)
    varying = fitted - fitted.mean(axis=0)
    slope = coef[-2] / max(np.ptp(drive), 1e-12)
    return {**entry, 'testable': True, 'degree': degree,
            'amplitude_m': float(np.sqrt(np.mean(np.sum(varying ** 2, axis=1)))),
            'slope_m_per_n': [float(v) for v in slope],
            'z': _z_from_p(stats.f.sf(f, q, dof))}


def _hysteresis(means, counts, drive, loading, sigma):
    """Loading/unloading gap at matched drive: the signature of tendon friction."""
    entry = {'signature': 'loading and unloading differ at the same tension: tendon_friction'}
    load = loading > 0.5
    if np.count_nonzero(load) < 2 or np.count_nonzero(~load) < 1:
        return {**entry, 'testable': False, 'amplitude_m': None, 'z': None,
                'note': 'needs holds reached by loading and by unloading'}
    order = np.argsort(drive[load])
    d_load, m_load = drive[load][order], means[load][order]
    n_load = float(np.mean(counts[load]))
    gaps, variance = [], []
    for d, m, n in zip(drive[~load], means[~load], counts[~load]):
        if d < d_load[0] - 1e-9 or d > d_load[-1] + 1e-9:
            continue
        ref = np.array([np.interp(d, d_load, m_load[:, a]) for a in range(2)])
        gaps.append(m[:2] - ref)
        if sigma is not None:
            variance.append(np.sum(sigma[:2] ** 2) * (1.0 / n + 1.0 / n_load))
    if not gaps:
        return {**entry, 'testable': False, 'amplitude_m': None, 'z': None,
                'note': 'no unloading hold inside the loading range'}
    gaps = np.array(gaps)
    square = np.sum(gaps ** 2, axis=1)
    entry.update(testable=True, pairs=len(gaps), gap_m=[float(v) for v in gaps.mean(0)])
    if sigma is None:
        # Each branch sits half the gap from their mean.
        return {**entry, 'amplitude_m': float(np.sqrt(square.mean())) / 2.0, 'z': None}
    variance = np.array(variance)
    chi2 = float(np.sum(square / variance))
    return {**entry, 'amplitude_m': float(np.sqrt(max(np.mean(square - variance), 0.0))) / 2,
            'z': _z_from_p(stats.chi2.sf(chi2, 2 * len(gaps)))}


def _tip_angle(residual, samples):
    """Residual along the predicted tip tangent: a constant there is a sensor offset."""
    entry = {'signature': 'constant error along the tip tangent, growing in the tip-angle '
                          'direction: sensor_offset'}
    if not np.isfinite(samples.angle).any():
        return {**entry, 'testable': False, 'amplitude_m': None, 'z': None,
                'note': 'no planar tip angle (a 3-D arm): the fits see the sensor offset'}
    c, s = np.cos(samples.angle), np.sin(samples.angle)
    tangential = residual[:, 0] * c + residual[:, 1] * s
    normal = -residual[:, 0] * s + residual[:, 1] * c
    mean_t, se_t = _cluster_mean(tangential, samples.segment)
    mean_n, se_n = _cluster_mean(normal, samples.segment)
    z = abs(mean_t) / se_t if np.isfinite(se_t) and se_t > 0 else None
    return {**entry, 'testable': True, 'tangential_mean_m': float(mean_t),
            'normal_mean_m': float(mean_n),
            'normal_z': float(abs(mean_n) / se_n) if np.isfinite(se_n) and se_n > 0 else None,
            'amplitude_m': float(abs(mean_t)), 'z': None if z is None else float(z)}


def _zero_tension(means, counts, drive, sigma):
    """Error in the holds with (almost) no bending drive: base_tilt shows here."""
    entry = {'signature': 'error with no bending drive: base_tilt (and an offset)'}
    if means.shape[0] == 0:
        return {**entry, 'testable': False, 'amplitude_m': None, 'z': None}
    small = np.abs(drive) <= max(0.5, 0.1 * np.max(np.abs(drive)))
    if not np.any(small):
        return {**entry, 'testable': False, 'amplitude_m': None, 'z': None,
                'note': 'no hold near zero bending drive'}
    m = means[small][:, :2]
    mean = m.mean(axis=0)
    if m.shape[0] >= 3:
        se = np.sqrt(np.sum(np.var(m, axis=0, ddof=1)) / m.shape[0])
    elif sigma is not None:
        se = np.sqrt(np.sum(sigma[:2] ** 2) / np.sum(counts[small]))
    else:
        se = np.nan
    norm = float(np.linalg.norm(mean))
    return {**entry, 'testable': True, 'holds': int(m.shape[0]),
            'mean_m': [float(v) for v in mean], 'amplitude_m': norm,
            'z': float(norm / se) if np.isfinite(se) and se > 0 else None}


def _asymmetry(means, drive):
    """Part of the error that is not mirror-symmetric in +/- bending: base_tilt."""
    entry = {'signature': 'error not mirror-symmetric between bending to +y and to -y: '
                          'base_tilt'}
    pos, neg = drive > 0.5, drive < -0.5
    if np.count_nonzero(pos) < 2 or np.count_nonzero(neg) < 1:
        return {**entry, 'testable': False, 'amplitude_m': None, 'z': None,
                'note': 'needs bending both ways (two-tendon data)'}
    order = np.argsort(drive[pos])
    d_pos, m_pos = drive[pos][order], means[pos][order]
    parts = []
    for d, m in zip(-drive[neg], means[neg]):
        if d < d_pos[0] or d > d_pos[-1]:
            continue
        ref = np.array([np.interp(d, d_pos, m_pos[:, a]) for a in range(2)])
        # A mirror-symmetric error has x even and y odd in the drive.
        parts.append([(ref[0] - m[0]) / 2.0, (ref[1] + m[1]) / 2.0])
    if not parts:
        return {**entry, 'testable': False, 'amplitude_m': None, 'z': None,
                'note': 'the two bending directions do not overlap in drive'}
    parts = np.array(parts)
    mean = parts.mean(axis=0)
    se = np.sqrt(np.sum(np.var(parts, axis=0, ddof=1)) / len(parts)) if len(parts) > 2 \
        else np.nan
    norm = float(np.linalg.norm(mean))
    return {**entry, 'testable': True, 'pairs': len(parts),
            'mean_m': [float(v) for v in mean], 'amplitude_m': norm,
            'z': float(norm / se) if np.isfinite(se) and se > 0 else None}


def _rate(residual, samples):
    """Regression of the residual on the predicted velocity: r = -lag * v (time_offset)."""
    entry = {'signature': 'error proportional to the tip velocity on ramps: time_offset'}
    v = samples.velocity
    r = residual[:, :2]
    ok = np.isfinite(r).all(axis=1) & np.isfinite(v).all(axis=1)
    a = np.sum(r[ok] * v[ok], axis=1)
    b = np.sum(v[ok] * v[ok], axis=1)
    if b.sum() <= 0 or np.count_nonzero(b > 0) < 10:
        return {**entry, 'testable': False, 'amplitude_m': None, 'z': None,
                'note': 'no motion: the data hold only static points'}
    lag = -a.sum() / b.sum()
    clusters = samples.segment[ok]
    per = np.bincount(clusters, a + lag * b)
    g = np.count_nonzero(np.bincount(clusters))
    se = np.sqrt(np.sum(per ** 2) * g / max(g - 1, 1)) / b.sum() if g > 1 else np.nan
    amplitude = abs(lag) * np.sqrt(b.sum() / samples.size)
    return {**entry, 'testable': True, 'lag_s': float(lag), 'lag_se_s': float(se),
            'amplitude_m': float(amplitude),
            'z': float(abs(lag) / se) if np.isfinite(se) and se > 0 else None}


def _time_trend(residual, samples):
    """Linear drift of the residual over the recording (x, y, z): a drifting tracker."""
    entry = {'signature': 'error drifting with time over the recording: outside the catalog'}
    ok = np.isfinite(residual).all(axis=1)
    t = samples.stamps[ok]
    if t.size < 10 or np.ptp(t) <= 0:
        return {**entry, 'testable': False, 'amplitude_m': None, 'z': None}
    tc = t - t.mean()
    stt = np.sum(tc ** 2)
    clusters = samples.segment[ok]
    g = np.count_nonzero(np.bincount(clusters))
    slopes, zs = [], []
    for a in range(3):
        y = residual[ok, a] - residual[ok, a].mean()
        slope = np.sum(tc * y) / stt
        per = np.bincount(clusters, tc * (y - slope * tc))
        se = np.sqrt(np.sum(per ** 2) * g / max(g - 1, 1)) / stt if g > 1 else np.nan
        slopes.append(slope)
        zs.append(abs(slope) / se if np.isfinite(se) and se > 0 else np.nan)
    slopes = np.array(slopes)
    amplitude = float(np.linalg.norm(slopes) * np.sqrt(stt / t.size))
    finite = [z for z in zs if np.isfinite(z)]
    return {**entry, 'testable': True, 'slope_m_per_s': [float(v) for v in slopes],
            'amplitude_m': amplitude, 'z': float(max(finite)) if finite else None}


def _within_hold_drift(residual, samples, sigma, min_samples=5):
    """
    Trend of the residual inside static holds: creep or drift.

    No catalog effect moves the tip while the tensions are held.
    """
    entry = {'signature': 'the tip moves while the tensions are held (creep, drift): '
                          'outside the catalog'}
    if sigma is None:
        return {**entry, 'testable': False, 'amplitude_m': None, 'z': None}
    chi2, dof, excess, total = 0.0, 0, 0.0, 0
    var = np.where(sigma > 0, sigma ** 2, np.inf)
    for idx, t in _hold_rows(residual, samples, min_samples):
        stt = np.sum(t ** 2)
        if stt <= 0:
            continue
        slope = t @ (residual[idx] - residual[idx].mean(axis=0)) / stt
        chi2 += float(np.sum(slope ** 2 * stt / var))
        dof += int(np.count_nonzero(np.isfinite(var) & (var < np.inf)))
        excess += float(np.sum(slope ** 2 * stt - np.where(np.isfinite(var), var, 0.0)))
        total += idx.size
    if dof == 0:
        return {**entry, 'testable': False, 'amplitude_m': None, 'z': None}
    return {**entry, 'testable': True, 'chi2_per_dof': chi2 / dof,
            'amplitude_m': float(np.sqrt(max(excess, 0.0) / total)),
            'z': _z_from_p(stats.chi2.sf(chi2, dof))}


def _autocorrelation(residual, samples, lag=2):
    """
    Covariance of the residual with itself ``lag`` samples later.

    White noise has none, so its square root is a noise-free estimate of the systematic
    RMS (a structure slower than the lag).
    """
    entry = {'signature': 'slowly varying (systematic) residual of any origin'}
    n = samples.size
    if n <= lag + 10:
        return {**entry, 'testable': False, 'amplitude_m': None, 'z': None}
    a, b = residual[:-lag], residual[lag:]
    same = (samples.unit[:-lag] == samples.unit[lag:]) & np.isfinite(a).all(1) & \
        np.isfinite(b).all(1)
    products = np.sum(a[same] * b[same], axis=1)
    mean, se = _cluster_mean(products, samples.unit[:-lag][same])
    centred = residual - np.nanmean(residual, axis=0)
    rho = []
    for k in range(3):
        x, y = centred[:-lag, k][same], centred[lag:, k][same]
        denom = np.sqrt(np.sum(x * x) * np.sum(y * y))
        rho.append(float(np.sum(x * y) / denom) if denom > 0 else 0.0)
    rho_xy = float(np.clip(np.mean(rho[:2]), 0.0, 0.999))
    return {**entry, 'testable': True, 'lag_samples': lag, 'rho': rho,
            'effective_fraction': (1.0 - rho_xy) / (1.0 + rho_xy),
            'amplitude_m': float(np.sqrt(max(mean, 0.0))),
            'z': float(mean / se) if np.isfinite(se) and se > 0 else None}


def _orientation(phi_residual, samples, noise):
    """Systematic orientation error at the holds [rad] (and its metres at the tip)."""
    entry = {'signature': 'tip orientation error: sensor mounting or a shape error'}
    sigma = noise.get('sigma_rad')
    means, counts = hold_means(phi_residual[:, None], samples)
    have = counts > 0
    if not np.any(have):
        return {**entry, 'testable': False, 'amplitude_rad': None, 'z': None,
                'structure': False}
    m, c = means[have][:, 0], counts[have]
    rms = float(np.sqrt(np.nanmean(phi_residual ** 2)))
    if sigma is None or sigma <= 0:
        return {**entry, 'testable': True, 'rms_rad': rms,
                'amplitude_rad': float(np.sqrt(np.mean(m ** 2))), 'z': None,
                'structure': False}
    amplitude = float(np.sqrt(max(np.mean(m ** 2 - sigma ** 2 / c), 0.0)))
    chi2 = float(np.sum(m ** 2 * c) / sigma ** 2)
    z = _z_from_p(stats.chi2.sf(chi2, m.size))
    return {**entry, 'testable': True, 'rms_rad': rms, 'amplitude_rad': amplitude, 'z': z,
            'structure': bool(amplitude >= STRUCTURE_RAD and z >= STRUCTURE_Z)}
