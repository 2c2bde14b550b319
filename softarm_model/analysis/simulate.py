"""
Digital twin: SYNTHETIC recordings from the model with effects, noise and clock faults.

Arrays in, a ``Recording`` out (``synthetic=True``); ``softarm simulate`` writes it as a bag.
The true arm is the model with ``truth`` params (any catalog effect switched on); the
recorded tensions carry the tension bias and noise, the tracker its noise, jitter, its own
rate and the clock offset.
"""
from dataclasses import dataclass

import numpy as np

from softarm_model.analysis.drift import DriftingTruth
from softarm_model.analysis.recording import PLATEAU_S, Recording, register, solve_batch, \
    turning_directions
from softarm_model.model import effects, solve
from softarm_model.model.effects import arm_params, quaternion_product, \
    rotation_quaternion
from softarm_model.model.inputs import TENDON_NAMES


@dataclass(frozen=True)
class Noise:
    """Measurement imperfections of a recording (standard deviations, SI units)."""

    tension_n: float = 0.03        # load-cell noise per sample [N]
    tracker_m: float = 0.0005      # tracker position noise per axis [m]
    tracker_rad: float = 0.003     # tracker angle noise [rad]
    jitter_s: float = 0.0005       # stamp jitter of both streams [s]
    tension_rate_hz: float = 100.0
    tracker_rate_hz: float = 50.0


def hold_profile(levels, hold_s=3.0, ramp_s=1.0, rate_hz=200.0, second=None):
    """
    Piecewise-linear tensions through ``levels`` [N]: ramp, hold, ramp, hold, ...

    ``second`` gives tendon_2 levels (same length) or None for a slack tendon_2. Returns
    (stamps (m,), tensions (m, 2)) sampled finely; the arm follows them quasi-statically.
    """
    levels = np.asarray(levels, dtype=float)
    second = np.zeros_like(levels) if second is None else np.asarray(second, dtype=float)
    return staircase(np.stack([levels, second], axis=-1), hold_s, ramp_s, rate_hz)


def staircase(levels, hold_s=3.0, ramp_s=1.0, rate_hz=200.0):
    """
    Piecewise-linear tensions through the rows of ``levels`` (k, tendons) [N].

    Hold the first row, ramp to the next, hold it, ... Returns (stamps (m,),
    tensions (m, tendons)).
    """
    levels = np.atleast_2d(np.asarray(levels, dtype=float))
    knots_t, rows = [0.0, hold_s], [levels[0], levels[0]]
    t = hold_s
    for row in levels[1:]:
        t += ramp_s
        knots_t.append(t)
        rows.append(row)
        t += hold_s
        knots_t.append(t)
        rows.append(row)
    rows = np.array(rows)
    stamps = np.arange(0.0, t + 0.5 / rate_hz, 1.0 / rate_hz)
    tensions = np.stack([np.interp(stamps, knots_t, rows[:, j]) for j in range(rows.shape[1])],
                        axis=-1)
    return stamps, tensions


def sweep_levels(low, high, steps, cycles=1):
    """Levels up from ``low`` to ``high`` and back down, ``cycles`` times (loading/unloading)."""
    up = np.linspace(low, high, steps)
    one = np.concatenate([up, up[-2::-1]])
    return np.concatenate([one] + [one[1:]] * (cycles - 1))


def simulate(truth, stamps, tensions, noise=Noise(), seed=0, start_time=0.0,
             description='synthetic recording', tip_disturbance=None, markers=0, drift=()):
    """
    Record a SYNTHETIC experiment of the arm ``truth`` driven by true base tensions.

    ``stamps``/``tensions`` describe the true tensions (fine sampling), one column per
    tendon of ``truth`` in its order. ``tip_disturbance`` is an optional callable (tracker
    stamps, true arm tensions, result) -> (n, 2) (or (n, 3) for a 3-D arm) added to the
    true sensor position: a way to put effects outside the catalog into test data.
    ``markers`` > 0 also records that many positions along the arm (flanges); a 3-D arm
    whose params define ``marker_points`` records those instead (docs/replay.md layout).
    ``drift``: ``analysis.drift.Drift`` parameters of the true arm that change linearly from
    the first to the last of ``stamps`` (``truth`` holds the other values).
    """
    rng = np.random.default_rng(seed)
    stamps = np.asarray(stamps, dtype=float)
    tensions = np.asarray(tensions, dtype=float)
    names = arm_params(truth).tendon_names
    if tensions.ndim != 2 or tensions.shape[1] != len(names):
        raise ValueError(f'tensions must have one column per tendon {list(names)}, got shape '
                         f'{tensions.shape}')
    count = len(names)
    duration = stamps[-1] - stamps[0]
    at = DriftingTruth(truth, drift, stamps[0], stamps[-1])

    def grid(rate):
        base = np.arange(stamps[0], stamps[0] + duration, 1.0 / rate)
        jittered = base + rng.normal(0.0, noise.jitter_s, base.size) if noise.jitter_s else base
        return np.sort(jittered)

    # Tension stream: the measured value is what reaches the arm plus the bias and noise.
    tension_stamps = grid(noise.tension_rate_hz)
    true_at_sensor = np.stack([np.interp(tension_stamps, stamps, tensions[:, j])
                               for j in range(count)], axis=-1)
    measured = at.over(tension_stamps, effects.recorded_tensions, true_at_sensor) + \
        rng.normal(0.0, noise.tension_n, true_at_sensor.shape)

    # Tracker stream: a pose stamped t shows the arm at tension time t - time_offset.
    tracker_stamps = grid(noise.tracker_rate_hz)
    arm_time = at.over(tracker_stamps, effects.arm_stamps, tracker_stamps)
    inside = (arm_time >= stamps[0]) & (arm_time <= stamps[-1])
    tracker_stamps, arm_time = tracker_stamps[inside], arm_time[inside]
    # The arm responds to the history effects' series (viscoelastic_lag) of the true tensions.
    reaching = effects.arm_history(truth, stamps, tensions)
    arm = np.stack([np.interp(arm_time, stamps, reaching[:, j]) for j in range(count)],
                   axis=-1)
    # The true arm's friction follows the direction of motion: it flips at turning points.
    fine = float(np.median(np.diff(stamps))) if stamps.size > 1 else 1.0
    true_dirs = turning_directions(tensions, truth.direction_threshold,
                                   plateau=max(3, int(round(PLATEAU_S / fine))), band=0.0)
    index = np.clip(np.searchsorted(stamps, arm_time, side='right') - 1, 0, stamps.size - 1)
    # Solve the true arm on the tensions that reach it (the bias is a sensor fault only).
    result = at.over(arm_time,
                     lambda p, t, d: solve_batch(arm_params(effects.at_arm(p)), t, d),
                     arm, true_dirs[index])
    if not np.all(result.ok):
        raise ValueError(f'simulated arm did not solve: {result.message}')
    metadata = {'synthetic': True, 'seed': seed, 'noise': vars(noise).copy()}
    if result.spatial:
        metadata['tendon_names'] = list(names)
        spatial = _spatial_streams(truth, result, tracker_stamps, arm, rng, noise, markers,
                                   tip_disturbance, metadata, at)
        return _recording(stamps, start_time, tension_stamps, measured, tracker_stamps,
                          description, metadata, *spatial)
    sensor = result.sensor.copy()
    if tip_disturbance is not None:
        sensor += tip_disturbance(tracker_stamps, arm, result)
    n = tracker_stamps.size
    tip = np.zeros((n, 3))
    tip[:, :2], tip_phi = at.over(tracker_stamps, effects.sensor_pose, sensor, result.phi[:, -1])
    tip += rng.normal(0.0, noise.tracker_m, tip.shape)
    tip_phi = tip_phi + rng.normal(0.0, noise.tracker_rad, n)

    marker_stamps = marker_positions = None
    if markers:
        # Flanges equally spaced along the undeformed arm, the last at the tip.
        arc = truth.length * np.arange(1, markers + 1) / markers
        marker_stamps = tracker_stamps
        marker_positions = np.zeros((n, markers, 3))
        marker_positions[..., :2] = at.over(tracker_stamps, register, result.points_at(arc))
        marker_positions += rng.normal(0.0, noise.tracker_m, marker_positions.shape)
        # Where the markers sit along the undeformed arm, for replay.
        metadata['marker_arc_positions'] = arc.tolist()

    return _recording(stamps, start_time, tension_stamps, measured, tracker_stamps,
                      description, metadata, tip, tip_phi, marker_stamps, marker_positions)


def _recording(stamps, start_time, tension_stamps, measured, tracker_stamps, description,
               metadata, tip, tip_phi, marker_stamps, marker_positions, quaternion=None):
    shift = start_time - stamps[0]
    return Recording(tension_stamps=tension_stamps + shift, tensions=measured,
                     tracker_stamps=tracker_stamps + shift, tip=tip, tip_phi=tip_phi,
                     marker_stamps=None if marker_stamps is None else marker_stamps + shift,
                     markers=marker_positions, synthetic=True, description=description,
                     metadata=metadata, tip_quaternion=quaternion)


def _spatial_streams(truth, result, tracker_stamps, arm, rng, noise, markers,
                     tip_disturbance, metadata, at=None):
    """
    Tracker streams of a 3-D arm: tip position, full orientation and markers, with noise.

    The tip orientation is the section frame R(L) (eq. 14-15), turned by a random rotation
    vector of ``noise.tracker_rad`` per axis in the section frame. Markers: the params'
    ``marker_points`` (all but the last, the tip tracker) or ``markers`` flanges on the axis.
    Positions and orientation are seen through ``tracker_registration``: R(r) p + d, R(r) R(L).
    ``at``: the drifting truth (analysis.drift.DriftingTruth), default ``truth`` throughout.
    """
    at = DriftingTruth(truth) if at is None else at
    n = tracker_stamps.size
    sensor = result.sensor.copy()
    if tip_disturbance is not None:
        extra = np.asarray(tip_disturbance(tracker_stamps, arm, result), dtype=float)
        sensor[:, :extra.shape[1]] += extra
    # The tracker sees the sensor through the sensor effects (tracker_registration).
    sensor, registered = at.over(tracker_stamps, effects.sensor_pose, sensor,
                                 result.quaternion[:, -1])
    tip = sensor + rng.normal(0.0, noise.tracker_m, sensor.shape)
    turn = rng.normal(0.0, noise.tracker_rad, (n, 3))
    wxyz = quaternion_product(registered, rotation_quaternion(turn))
    quaternion = wxyz[:, [1, 2, 3, 0]]
    x, y, z, w = quaternion.T
    tip_phi = np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))
    defined = arm_params(truth).markers
    marker_stamps = positions = None
    if defined and markers:
        raise ValueError(f'the params define markers {[m.name for m in defined]} '
                         f'(marker_points): they are recorded; drop --markers')
    if len(defined) > 1:
        positions = result.markers[:, :-1].copy()
    elif markers:
        arc = truth.length * np.arange(1, markers + 1) / markers
        positions = result.points_at(arc)
        metadata['marker_arc_positions'] = arc.tolist()
    if positions is not None:
        marker_stamps = tracker_stamps
        positions = at.over(tracker_stamps, register, positions) + \
            rng.normal(0.0, noise.tracker_m, positions.shape)
    return tip, tip_phi, marker_stamps, positions, quaternion


# Effects OUTSIDE the catalog (model.effects.EFFECTS), for testing that discovery does not
# claim to explain what the model cannot represent. Each is physically plausible.


def creep(truth, fraction=0.05, tau_s=2.0):
    """
    Make a ``tip_disturbance`` of viscoelastic creep: a standard linear solid.

    After each tension change the arm keeps deforming: its displacement from the unloaded
    shape relaxes toward (1 + ``fraction``) times the elastic one with time constant
    ``tau_s``, so the tip moves while the tensions are held. The arm is taken as relaxed at
    the first tracker sample.
    """
    rest = solve(arm_params(effects.at_arm(truth)), [0.0, 0.0]).sensor

    def disturbance(stamps, arm, result):
        elastic = result.sensor - rest
        state = elastic[0].copy()
        out = np.empty_like(elastic)
        previous = stamps[0]
        for i, (t, target) in enumerate(zip(stamps, elastic)):
            state += (1.0 - np.exp(-(t - previous) / tau_s)) * (target - state)
            out[i] = state
            previous = t
        return fraction * out

    return disturbance


def tracker_rotation(angle_rad):
    """
    Make a ``tip_disturbance``: the tracker frame rotated about z by ``angle_rad``.

    A registration error against softarm_base: every measured position turns rigidly.
    """
    c, s = np.cos(angle_rad), np.sin(angle_rad)

    def disturbance(stamps, arm, result):
        x, y = result.sensor[:, 0], result.sensor[:, 1]
        return np.stack([c * x - s * y - x, s * x + c * y - y], axis=-1)

    return disturbance


def out_of_plane(recording, fraction):
    """
    Return ``recording`` with an out-of-plane deflection added to the tracker z.

    A tendon routed slightly off the bending plane bends the arm out of it in proportion to
    the in-plane bending: z gains ``fraction`` times the tip's y (SYNTHETIC; planar effects
    cannot explain it).
    """
    tip = recording.tip.copy()
    tip[:, 2] += fraction * tip[:, 1]
    return Recording(recording.tension_stamps, recording.tensions, recording.tracker_stamps,
                     tip, recording.tip_phi, recording.marker_stamps, recording.markers,
                     recording.synthetic,
                     f'{recording.description}; out-of-plane deflection z = {fraction:g} y',
                     dict(recording.metadata, out_of_plane_fraction=fraction),
                     recording.tip_quaternion)


def antagonistic_profile(high=8.0, pretension=1.0, steps=4, hold_s=3.0, ramp_s=1.0,
                         rate_hz=200.0, tendons=len(TENDON_NAMES)):
    """
    Staircases bending every way with all ``tendons`` under ``pretension`` [N].

    tendon_1 climbs from the pretension to ``high`` in ``steps`` levels and back (bending
    toward its side), then tendon_2 does the same, and so on. Returns (stamps, tensions).
    """
    up = np.linspace(pretension, high, steps + 1)
    side = np.concatenate([up, up[-2::-1]])
    columns = []
    for j in range(tendons):
        parts = [side if k == j else np.full(side.size, pretension) for k in range(tendons)]
        columns.append(np.concatenate([parts[0]] + [p[1:] for p in parts[1:]]))
    return staircase(np.stack(columns, axis=-1), hold_s=hold_s, ramp_s=ramp_s,
                     rate_hz=rate_hz)


def controller_profile(duration_s=120.0, low=1.0, high=8.0, band_hz=(0.05, 0.25), seed=0,
                       rate_hz=200.0, tendons=len(TENDON_NAMES)):
    """
    Smooth band-limited tensions as a controller tracking a moving target makes: no holds.

    Each of ``tendons`` independently follows a random sum of sines with frequencies in
    ``band_hz``, scaled to [``low``, ``high``] N, so all are active (``low`` is the
    pretension) and each reverses its direction of motion every few seconds. Returns
    (stamps, tensions).
    """
    rng = np.random.default_rng(seed)
    stamps = np.arange(0.0, duration_s + 0.5 / rate_hz, 1.0 / rate_hz)
    tensions = np.empty((stamps.size, tendons))
    for j in range(tendons):
        freqs = rng.uniform(band_hz[0], band_hz[1], 8)
        phases = rng.uniform(0.0, 2 * np.pi, 8)
        amps = rng.uniform(0.5, 1.0, 8)
        wave = np.sum(amps[:, None] * np.sin(2 * np.pi * freqs[:, None] * stamps[None, :] +
                                             phases[:, None]), axis=0)
        wave = (wave - wave.min()) / max(np.ptp(wave), 1e-12)
        tensions[:, j] = low + (high - low) * wave
    return stamps, tensions


@dataclass(frozen=True)
class Faults:
    """Tracker faults: spikes on a fraction of samples, dropouts, duplicated messages."""

    outliers: float = 0.0          # fraction of tracker samples with a spike
    spike_m: tuple = (0.005, 0.03)  # spike size range [m]
    dropout_s: float = 0.0         # length of each dropout [s]
    dropout_every_s: float = 40.0  # one dropout per this much recording (at least one)
    duplicates: float = 0.0        # fraction of tracker messages sent twice


def add_faults(recording, faults, seed=0):
    """
    Return ``recording`` with tracker ``faults`` (SYNTHETIC, as a magnetic tracker near metal).

    Spikes move a sample by 5-30 mm in a random direction; a dropout removes every sample
    in a window; a duplicate repeats a message with the same stamp and content. The
    metadata records what was done (``faults``).
    """
    rng = np.random.default_rng(seed + 7919)
    stamps, tip, phi = recording.tracker_stamps, recording.tip.copy(), recording.tip_phi.copy()
    n = stamps.size
    info = {'outliers': 0, 'dropouts': [], 'duplicates': 0}
    if faults.outliers > 0:
        hit = np.flatnonzero(rng.random(n) < faults.outliers)
        size = rng.uniform(*faults.spike_m, hit.size)
        direction = rng.normal(size=(hit.size, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        tip[hit] += size[:, None] * direction
        info['outliers'] = int(hit.size)
    keep = np.ones(n, bool)
    if faults.dropout_s > 0 and n:
        span = stamps[-1] - stamps[0]
        count = max(1, int(round(span / faults.dropout_every_s)))
        for k in range(count):
            lo = stamps[0] + span * (k + rng.uniform(0.2, 0.8)) / count
            lo = min(lo, stamps[-1] - faults.dropout_s)
            gone = (stamps >= lo) & (stamps < lo + faults.dropout_s)
            keep &= ~gone
            info['dropouts'].append([float(lo - stamps[0]), float(faults.dropout_s)])
    index = np.flatnonzero(keep)
    if faults.duplicates > 0:
        twice = index[rng.random(index.size) < faults.duplicates]
        index = np.sort(np.concatenate([index, twice]), kind='stable')
        info['duplicates'] = int(twice.size)
    info['removed_by_dropouts'] = int(n - np.count_nonzero(keep))
    quaternion = recording.tip_quaternion
    return Recording(recording.tension_stamps, recording.tensions, stamps[index], tip[index],
                     phi[index], recording.marker_stamps, recording.markers,
                     recording.synthetic, recording.description,
                     dict(recording.metadata, faults=dict(vars(faults), **info)),
                     None if quaternion is None else quaternion[index])
