"""
Static holds: plateaus of steady tension, the trials of Table I and of calibration.

One detector for replay's hold table, calibration's trials and discovery's noise floor.
"""
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Hold:
    """One plateau: its time span, mean tensions and the tracker samples inside it."""

    start: float               # [s]
    end: float                 # [s]
    tensions: np.ndarray       # (tendons,) mean measured tensions [N]
    tension_std: np.ndarray    # (tendons,) scatter of the measured tensions [N]
    tracker_index: np.ndarray  # indices into recording.tracker_stamps
    tip_mean: np.ndarray       # (3,) mean tracker position [m]
    tip_std: np.ndarray        # (3,) scatter of the tracker position [m]

    @property
    def samples(self):
        """Return the number of tracker samples in the hold."""
        return int(self.tracker_index.size)


def _rolling_range(values, window):
    """Max minus min of each centred window of ``window`` samples (edges use what exists)."""
    half = window // 2
    padded = np.pad(values, half, mode='edge')
    view = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1)
    return view.max(axis=1) - view.min(axis=1)


def find_holds(recording, window_s=0.5, tolerance_n=None, min_duration_s=0.5, settle_s=0.2,
               min_samples=1):
    """
    Return the static holds of ``recording`` in time order.

    A tension sample is steady when, over a centred ``window_s`` window, each tendon's
    smoothed tension varies by less than ``tolerance_n`` (default: 0.05 N plus 6x the
    sample-to-sample noise estimated from the data). Runs of steady samples lasting at
    least ``min_duration_s`` are holds; ``settle_s`` is trimmed from both ends.
    """
    stamps, tensions = recording.tension_stamps, recording.tensions
    if stamps.size < 3:
        return []
    dt = float(np.median(np.diff(stamps)))
    window = max(3, int(round(window_s / dt)) | 1)
    kernel = np.ones(max(1, window // 5)) / max(1, window // 5)
    if tolerance_n is None:
        # Noise of one sample from the differences (robust MAD), per tendon.
        noise = 1.4826 * np.median(np.abs(np.diff(tensions, axis=0)), axis=0) / np.sqrt(2)
        tolerance_n = 0.05 + 6.0 * noise / np.sqrt(kernel.size)
    count = tensions.shape[1]      # one column per tendon of the recording
    tolerance_n = np.broadcast_to(np.asarray(tolerance_n, dtype=float), (count,))
    steady = np.ones(stamps.size, bool)
    for j in range(count):
        smooth = np.convolve(tensions[:, j], kernel, mode='same')
        steady &= _rolling_range(smooth, window) < tolerance_n[j]
    holds = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], steady.view(np.int8), [0]])))
    for first, stop in zip(edges[::2], edges[1::2]):
        start, end = stamps[first] + settle_s, stamps[stop - 1] - settle_s
        if end - start < min_duration_s - 2 * settle_s or end <= start:
            continue
        in_t = (stamps >= start) & (stamps <= end)
        idx = np.flatnonzero((recording.tracker_stamps >= start) &
                             (recording.tracker_stamps <= end))
        if idx.size < min_samples:
            continue
        tips = recording.tip[idx]
        holds.append(Hold(start=float(start), end=float(end),
                          tensions=tensions[in_t].mean(axis=0),
                          tension_std=tensions[in_t].std(axis=0),
                          tracker_index=idx,
                          tip_mean=tips.mean(axis=0) if idx.size else np.full(3, np.nan),
                          tip_std=tips.std(axis=0) if idx.size > 1 else np.zeros(3)))
    return holds
