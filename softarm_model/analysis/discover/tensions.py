"""Discovery stage 1: the recording's tensions denoised (errors in variables)."""
import numpy as np

from softarm_model.analysis.discover.rules import DENOISE_DETECT_S, DENOISE_RAMP_S, \
    DENOISE_STEADY_S


def denoised_tensions(stamps, tensions, steady_s=DENOISE_STEADY_S, ramp_s=DENOISE_RAMP_S,
                      detect_s=DENOISE_DETECT_S):
    """
    Tensions denoised for the analysis (errors in variables); returns (tensions, info).

    Noisy measured tensions bias a fit in two ways: clipping a slack tendon's reading at
    zero adds E[max(e, 0)] = sigma / sqrt(2 pi) of phantom tension to every prediction (it
    would be fitted as a small base tilt or payload), and interpolating between noisy
    samples halves the prediction noise half-way between samples, which pulls a fitted
    time offset toward half a sample period. Each tendon gets a centred running mean over
    ``ramp_s`` everywhere and over up to ``steady_s`` where it stays within its noise band
    over ``detect_s``; the window never reaches past a steady stretch. Centred means keep
    linear ramps and drifts unbiased; corners are rounded symmetrically, which cancels
    between a ramp's two ends.
    """
    tensions = np.asarray(tensions, dtype=float)
    n = stamps.size
    out = tensions.copy()
    info = {'ramp_window_s': ramp_s, 'steady_window_s': steady_s, 'steady_detect_s': detect_s,
            'steady_fraction': [], 'noise_n': []}
    if n < 8:
        return out, info
    dt = float(np.median(np.diff(stamps)))
    half = max(1, int(round(detect_s / 2 / dt)))
    wide = max(1, int(round(steady_s / 2 / dt)))
    short = max(1, int(round(ramp_s / 2 / dt)))
    idx = np.arange(n)
    for j in range(tensions.shape[1]):
        x = tensions[:, j]
        noise = 1.4826 * np.median(np.abs(np.diff(x))) / np.sqrt(2)
        csum = np.concatenate([[0.0], np.cumsum(x)])

        def running(first, stop, radius_max):
            i = idx[first:stop]
            radius = np.minimum(np.minimum(i - first, stop - 1 - i), radius_max)
            return (csum[i + radius + 1] - csum[i - radius]) / (2 * radius + 1)

        smooth = running(0, n, short)
        padded = np.pad(smooth, half, mode='edge')
        view = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1)
        steady = (view.max(axis=1) - view.min(axis=1)) < \
            0.02 + 6.0 * noise / np.sqrt(2 * short + 1)
        out[:, j] = smooth
        edges = np.flatnonzero(np.diff(np.concatenate([[0], steady.view(np.int8), [0]])))
        for first, stop in zip(edges[::2], edges[1::2]):
            out[first:stop, j] = running(first, stop, wide)
        info['steady_fraction'].append(float(np.mean(steady)))
        info['noise_n'].append(float(noise))
    return out, info
