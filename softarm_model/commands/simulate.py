"""Simulate a recording (digital twin) and write it as a SYNTHETIC bag in the recorded layout."""
import argparse
import os

import numpy as np

from softarm_model.analysis.drift import Drift
from softarm_model.analysis.simulate import add_faults, antagonistic_profile, \
    controller_profile, Faults, hold_profile, Noise, simulate, staircase, sweep_levels
from softarm_model.bag import write_recording
from softarm_model.commands.common import add_params_argument, params_from
from softarm_model.commands.common import finite_float
from softarm_model.commands.outputs import check_output
from softarm_model.model import EFFECTS
from softarm_model.model.effects import arm_params, catalog, label, parts_of, TENDON_EFFECTS
from softarm_model.model.inputs import TENDON_NAMES
from softarm_model.model.scalars import select

START_TIME = 1767225600.0   # 2026-01-01T00:00:00Z: a fixed epoch keeps output reproducible
MAX_RATE_HZ = 100000.0      # per stream
MAX_SAMPLES = 20_000_000    # tension + tracker samples in one bag (about 2 GiB of arrays)
_FINITE = ('low', 'high', 'hold', 'ramp', 'duration', 't2', 'tracker_noise',
           'tracker_angle_noise', 'tension_noise', 'jitter', 'tension_rate', 'tracker_rate',
           'start_time')
_NOT_NEGATIVE = ('tracker_noise', 'tracker_angle_noise', 'tension_noise', 'jitter')


def check_arguments(args):
    """Raise ValueError naming the option for a value simulate cannot use."""
    for name in _FINITE:
        value = getattr(args, name)
        if value is not None and not np.isfinite(value):
            raise ValueError(f'--{name.replace("_", "-")} must be a finite number, got {value}')
    for name in _NOT_NEGATIVE:
        if getattr(args, name) < 0:
            raise ValueError(f'--{name.replace("_", "-")} must be >= 0, got '
                             f'{getattr(args, name)}')
    for name in ('tension_rate', 'tracker_rate'):
        rate = getattr(args, name)
        if not 0 < rate <= MAX_RATE_HZ:
            raise ValueError(f'--{name.replace("_", "-")} must be in (0, {MAX_RATE_HZ:g}] Hz, '
                             f'got {rate:g}')
    if args.duration is not None and args.duration <= 0:
        raise ValueError(f'--duration must be > 0 s, got {args.duration:g}')
    if not 0 < args.start_time < 2 ** 31 - 1e6:
        raise ValueError(f'--start-time must be in (0, 2^31) s since the epoch (ROS Time), '
                         f'got {args.start_time:g}')
    if args.markers < 0:
        raise ValueError('--markers must be >= 0')


def _check_size(args, stamps):
    duration = float(stamps[-1] - stamps[0])
    samples = duration * (args.tension_rate + args.tracker_rate)
    if samples > MAX_SAMPLES:
        raise ValueError(f'{duration:g} s at {args.tension_rate:g} + {args.tracker_rate:g} Hz '
                         f'is {samples:.3g} samples, more than {MAX_SAMPLES:.3g}: shorten '
                         f'--duration or lower the rates')


def _effect(text):
    name, sep, value = text.partition('=')
    head = name.split('.')[0]
    if not sep or not (name in EFFECTS or (head in TENDON_EFFECTS and '.' in name)):
        raise argparse.ArgumentTypeError(
            f'expected NAME=VALUE with NAME one of {", ".join(EFFECTS)} or a per-tendon '
            f'{"/".join(TENDON_EFFECTS)}.TENDON, got {text!r}')
    parts = EFFECTS[name].components if name in EFFECTS else (None,)
    try:
        values = [float(v) for v in value.split(',')]
    except ValueError:
        raise argparse.ArgumentTypeError(f'{name}: {value!r} is not a number') from None
    # A multi-parameter effect's count depends on the arm (3-D adds parameters): see run.
    if len(parts) == 1 and len(values) != 1 and not _grows(name):
        raise argparse.ArgumentTypeError(f'{name} takes 1 value, got {value!r}')
    return name, values[0] if len(values) == 1 else tuple(values)


def _grows(name):
    """Return True for an effect a 3-D arm gives more parameters (base_tilt)."""
    return name in EFFECTS and bool(getattr(EFFECTS[name], 'spatial', ()))


def truth_effect(name, params):
    """Return the catalog entry ``name`` (a per-tendon label too) for the arm of ``params``."""
    try:
        found = catalog(params, [name])
    except ValueError as error:
        raise ValueError(f'--effect {name}: {error}') from None
    if len(found) != 1:
        raise ValueError(f'--effect {name}: name one tendon, e.g. {label(found[0])}')
    return found[0]


def _drift(text):
    name, sep, values = text.partition('=')
    start, colon, end = values.partition(':')
    try:
        if not sep or not colon or not name.strip():
            raise ValueError
        return name.strip(), float(start), float(end)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected NAME=START:END, e.g. ei_scale=1.0:1.15, '
                                         f'got {text!r}') from None


def drifts_from(args, params):
    """Return the ``analysis.drift.Drift`` list of ``--drift`` (unknown names: ValueError)."""
    if not args.drift:
        return []
    try:
        # A history effect (viscoelastic_lag) filters the whole tension series: not drifted.
        chosen = select(params, [name for name, _, _ in args.drift], exclude_kinds=('history',))
    except ValueError as err:
        raise ValueError(f'--drift: {err}') from None
    out = []
    for parameter, (name, start, end) in zip(chosen, args.drift):
        if not (np.isfinite(start) and np.isfinite(end)):
            raise ValueError(f'--drift {name}: START and END must be finite numbers')
        out.append(Drift(parameter, start, end))
    return out


def _tension(text):
    name, sep, value = text.partition('=')
    try:
        if not sep or not name.strip():
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected NAME=TENSION, got {text!r}') from None


def _levels(text):
    try:
        levels = [float(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected comma-separated tensions, got {text!r}')
    if not levels:
        raise argparse.ArgumentTypeError('expected at least one tension level')
    return levels


def add_arguments(parser):
    """Declare the options of ``softarm simulate``."""
    parser.add_argument('--out', metavar='DIR', default=os.path.join('out', 'simulated'),
                        help='bag directory to write (default: out/simulated)')
    add_params_argument(parser)
    profile = parser.add_argument_group('tension profile (--tendon, default the first)')
    profile.add_argument('--profile',
                         choices=('sweep', 'steps', 'ramp', 'antagonistic', 'controller'),
                         default='sweep',
                         help='sweep: holds up from --low to --high and back down; steps: '
                              'holds at --levels; ramp: continuous up and down (no holds); '
                              'antagonistic: staircases bending both ways over --pretension; '
                              'controller: smooth band-limited tensions on both tendons, no '
                              'holds (--duration, default 120 s)')
    profile.add_argument('--pretension', type=finite_float, default=1.0,
                         help='antagonistic/controller: lowest tension of both tendons [N]')
    profile.add_argument('--low', type=finite_float, default=0.5, help='lowest tension [N]')
    profile.add_argument('--high', type=finite_float, default=10.0, help='highest tension [N]')
    profile.add_argument('--steps', type=int, default=8, help='sweep levels from low to high')
    profile.add_argument('--cycles', type=int, default=1, help='up-and-down sweep cycles')
    profile.add_argument('--levels', type=_levels, help='steps profile: T1 levels, "1,4,8"')
    profile.add_argument('--hold', type=finite_float, default=6.0, help='hold time per level [s]')
    profile.add_argument('--ramp', type=finite_float, default=2.0,
                         help='ramp time between levels [s]')
    profile.add_argument('--duration', type=finite_float,
                         help='total duration [s]: scales hold and ramp times to fit')
    profile.add_argument('--second', choices=('slack', 'constant', 'mirror'), default='slack',
                         help='tendon_2: slack (0 N), constant (--t2) or mirror (an '
                              'antagonist: high when tendon_1 is low, T2 = min + max - T1)')
    profile.add_argument('--t2', type=finite_float, default=0.0, help='tendon_2 tension [N]')
    profile.add_argument('--tendon', metavar='NAME',
                         help='sweep/steps/ramp: the tendon that follows the profile (default: '
                              "the params file's first tendon); --second then means the "
                              'other tendon of a two-tendon file')
    profile.add_argument('--tension', type=_tension, action='append', default=[],
                         metavar='NAME=T',
                         help='sweep/steps/ramp: hold tendon NAME at T [N] (the others are '
                              'slack); repeatable, for files with any number of tendons')
    truth = parser.add_argument_group('the simulated arm and its measurement')
    truth.add_argument('--effect', type=_effect, action='append', default=[],
                       metavar='NAME=VALUE',
                       help=f'switch on an effect in the true arm ({", ".join(EFFECTS)}); '
                            'a multi-parameter effect takes its values comma-separated, '
                            'e.g. tracker_registration=0.05,0.003,-0.002 (angle_rad, dx_m, '
                            'dy_m; a 3-D arm adds angle_x_rad, angle_y_rad, dz_m), '
                            'base_tilt=0.05,0.02 on a 3-D arm (angle_rad, angle_y_rad); '
                            'per tendon of a 3-D arm: tendon_bias.tendon_1=0.4, '
                            'tendon_gain.tendon_2=1.2; repeatable')
    truth.add_argument('--drift', type=_drift, action='append', default=[],
                       metavar='NAME=START:END',
                       help='a parameter of the true arm that changes linearly from START to '
                            'END over the recording, e.g. ei_scale=1.0:1.15 or (3-D) '
                            'tendon_bias.tendon_1=0:0.3: any scalar of the effect catalog or '
                            'the stiffness (model.scalars); repeatable')
    noise = Noise()
    truth.add_argument('--tracker-noise', type=finite_float, default=noise.tracker_m,
                       help=f'tracker position noise per axis [m] (default {noise.tracker_m})')
    truth.add_argument('--tracker-angle-noise', type=finite_float, default=noise.tracker_rad,
                       help=f'tracker angle noise [rad] (default {noise.tracker_rad})')
    truth.add_argument('--tension-noise', type=finite_float, default=noise.tension_n,
                       help=f'load-cell noise [N] (default {noise.tension_n})')
    truth.add_argument('--jitter', type=finite_float, default=noise.jitter_s,
                       help=f'stamp jitter of both streams [s] (default {noise.jitter_s})')
    truth.add_argument('--tension-rate', type=finite_float, default=noise.tension_rate_hz,
                       help=f'tension rate [Hz] (default {noise.tension_rate_hz:g})')
    truth.add_argument('--tracker-rate', type=finite_float, default=noise.tracker_rate_hz,
                       help=f'tracker rate [Hz] (default {noise.tracker_rate_hz:g}; the '
                            f'streams are not synchronised)')
    truth.add_argument('--markers', type=int, default=0,
                       help='also record N positions along the arm (/tracker/markers)')
    truth.add_argument('--seed', type=int, default=0, help='random seed')
    faults = parser.add_argument_group('tracker faults')
    faults.add_argument('--outliers', type=finite_float, default=0.0, metavar='FRACTION',
                        help='fraction of tracker samples with a 5-30 mm spike')
    faults.add_argument('--dropout', type=finite_float, default=0.0, metavar='SECONDS',
                        help='tracker dropouts of this length, one per 40 s (at least one)')
    faults.add_argument('--duplicates', type=finite_float, default=0.0, metavar='FRACTION',
                        help='fraction of tracker messages sent twice (same stamp, content)')
    parser.add_argument('--start-time', type=finite_float, default=START_TIME,
                        help='stamp of the first sample [s since the epoch]')
    parser.add_argument('--compression', choices=('none', 'zstd', 'lz4'), default='zstd',
                        help='MCAP chunk compression (default zstd)')
    parser.add_argument('--description', default='', help='text stored with the bag')


def _columns(args, names):
    """Return (index of the driven tendon, {index: constant tension}) of the options."""
    driven = args.tendon or names[0]
    if driven not in names:
        raise ValueError(f'--tendon {driven}: not a tendon of the params file {list(names)}')
    held = {}
    for name, value in args.tension:
        if name not in names or name == driven:
            raise ValueError(f'--tension {name}: give another tendon of the params file '
                             f'{[n for n in names if n != driven]}')
        if not np.isfinite(value):
            raise ValueError(f'--tension {name}: must be a finite number, got {value}')
        held[names.index(name)] = value
    if (args.second != 'slack' or args.t2) and len(names) != len(TENDON_NAMES):
        raise ValueError(f'--second/--t2 name the other tendon of a two-tendon file; this one '
                         f'has {len(names)} {list(names)}: use --tension NAME=T')
    if held and args.second != 'slack':
        raise ValueError('--tension and --second both set the other tendon: give one')
    return names.index(driven), held


def profile_from(args, names=TENDON_NAMES):
    """Return the true tension profile (stamps, tensions (m, tendons)) the options describe."""
    names = list(names)
    if args.profile in ('antagonistic', 'controller'):
        if args.tendon or args.tension:
            raise ValueError(f'--tendon/--tension shape the sweep, steps and ramp profiles, not '
                             f'{args.profile} (every tendon moves)')
        if not 0 <= args.pretension < args.high:
            raise ValueError('--pretension must be >= 0 N and below --high')
        if args.profile == 'controller':
            duration = args.duration or 120.0
            if duration < 5:
                raise ValueError('--duration must be >= 5 s for the controller profile')
            profile = controller_profile(duration, args.pretension, args.high, seed=args.seed,
                                         tendons=len(names))
            return profile, np.zeros(0)
        hold, ramp = args.hold, args.ramp
        if args.duration:
            levels = 2 * len(names) * (args.steps - 1) + 1
            scale = args.duration / (hold * levels + ramp * (levels - 1))
            hold, ramp = hold * scale, ramp * scale
        profile = antagonistic_profile(args.high, args.pretension, args.steps - 1, hold, ramp,
                                       tendons=len(names))
        return profile, np.zeros(0)
    if args.profile == 'steps':
        if not args.levels:
            raise ValueError('--profile steps needs --levels')
        levels = np.asarray(args.levels)
    elif args.profile == 'sweep':
        if args.steps < 2 or args.cycles < 1:
            raise ValueError('--steps must be >= 2 and --cycles >= 1')
        levels = sweep_levels(args.low, args.high, args.steps, args.cycles)
    else:
        levels = np.array([args.low, args.high, args.low] * args.cycles)
    hold = 0.0 if args.profile == 'ramp' else args.hold
    ramp = args.ramp
    if args.duration is not None:
        scale = args.duration / (hold * levels.size + ramp * (levels.size - 1))
        hold, ramp = hold * scale, ramp * scale
    if hold < 0 or ramp <= 0:
        raise ValueError('hold must be >= 0 s and ramp > 0 s')
    driven, held = _columns(args, names)
    second = {'slack': None, 'constant': np.full(levels.size, args.t2),
              'mirror': levels.min() + levels.max() - levels}[args.second]
    if np.any(levels < 0) or (second is not None and np.any(second < 0)) or \
            any(v < 0 for v in held.values()):
        raise ValueError('tensions must be >= 0 N (a tendon cannot push)')
    if driven == 0 and not held and len(names) == len(TENDON_NAMES):
        return hold_profile(levels, hold_s=hold, ramp_s=ramp, second=second), levels
    rows = np.zeros((levels.size, len(names)))
    rows[:, driven] = levels
    if second is not None:
        rows[:, 1 - driven] = second
    for j, value in held.items():
        rows[:, j] = value
    return staircase(rows, hold_s=hold, ramp_s=ramp), levels


def describe(args, levels, effects, names=TENDON_NAMES):
    """One line saying what was simulated (stored in the bag)."""
    names = list(names)
    shape = {'sweep': f'sweep {args.low:g}-{args.high:g} N in {args.steps} levels up and '
                      f'down x{args.cycles}',
             'steps': f'holds at {", ".join(f"{v:g}" for v in levels)} N',
             'ramp': f'ramps {args.low:g}-{args.high:g} N x{args.cycles}',
             'antagonistic': f'staircases {args.pretension:g}-{args.high:g} N bending both ways',
             'controller': f'controller-like smooth tensions {args.pretension:g}-{args.high:g} '
                           'N, no holds'}[args.profile]
    driven = args.tendon or names[0]
    other = ([n for n in names if n != driven] or [TENDON_NAMES[1]])[0]
    second = {'slack': f'{other} slack', 'constant': f'{other} at {args.t2:g} N',
              'mirror': f'{other} mirrored'}[args.second]
    if len(names) != len(TENDON_NAMES) or args.tension:
        held = dict(args.tension)
        second = ', '.join(f'{n} at {held[n]:g} N' if n in held else f'{n} slack'
                           for n in names if n != driven)
    multi = args.profile in ('antagonistic', 'controller')   # every tendon follows it
    if not multi and (driven != names[0] or len(names) != len(TENDON_NAMES)):
        shape = f'{driven}: {shape}'
    if multi:
        second = 'both tendons active' if len(names) == len(TENDON_NAMES) else \
            f'all {len(names)} tendons active'
    faults = [f'{label} {value:g}' for label, value in (
        ('outliers', args.outliers), ('dropouts s', args.dropout),
        ('duplicates', args.duplicates)) if value]
    if faults:
        second += '; tracker faults: ' + ', '.join(faults)
    truth = ', '.join(f'{k}=' + ','.join(f'{v:g}' for v in np.atleast_1d(value))
                      for k, value in effects.items()) or 'no effect'
    drift = getattr(args, 'drift', None) or ()
    if drift:
        truth += '; drifting linearly over the recording: ' + ', '.join(
            f'{name} {start:g}->{end:g}' for name, start, end in drift)
    text = (f'SYNTHETIC (softarm simulate): {shape}, {second}; true arm: {truth}; tracker '
            f'noise {args.tracker_noise * 1e3:g} mm, tension noise {args.tension_noise:g} N, '
            f'seed {args.seed}')
    return f'{text}. {args.description}' if args.description else text


def run(args):
    """Simulate and write the bag; print what was written."""
    check_arguments(args)
    check_output(args.out, bag_out=True)
    params = params_from(args)
    effects = dict(args.effect)
    truth = params
    for name, value in effects.items():
        truth = truth_effect(name, params).apply(truth, value)
    drift = drifts_from(args, truth)
    names = arm_params(params).tendon_names
    (stamps, tensions), levels = profile_from(args, names)
    _check_size(args, stamps)
    noise = Noise(tension_n=args.tension_noise, tracker_m=args.tracker_noise,
                  tracker_rad=args.tracker_angle_noise, jitter_s=args.jitter,
                  tension_rate_hz=args.tension_rate, tracker_rate_hz=args.tracker_rate)
    if not (0 <= args.outliers <= 1 and 0 <= args.duplicates <= 1 and args.dropout >= 0):
        raise ValueError('--outliers and --duplicates must lie in [0, 1], --dropout >= 0')
    description = describe(args, levels, effects, names)
    recording = simulate(truth, stamps, tensions, noise=noise, seed=args.seed,
                         start_time=args.start_time, description=description,
                         markers=args.markers, drift=drift)
    if args.outliers or args.dropout or args.duplicates:
        recording = add_faults(recording, Faults(outliers=args.outliers,
                                                 dropout_s=args.dropout,
                                                 duplicates=args.duplicates), seed=args.seed)
    recording.metadata['truth_effects'] = {
        name: dict(zip((p.parameter for p in parts_of(truth_effect(name, params), params)),
                       np.atleast_1d(value).tolist())) for name, value in effects.items()}
    if drift:
        recording.metadata['truth_drift'] = {d.parameter.name: [d.start, d.end] for d in drift}
    recording.metadata['profile'] = {'kind': args.profile, 'levels_n': levels.tolist(),
                                     'second': args.second, 't2_n': args.t2,
                                     'pretension_n': args.pretension}
    if args.tendon or args.tension or len(names) != len(TENDON_NAMES):
        recording.metadata['profile'].update(tendon=args.tendon or names[0],
                                             tensions_n=dict(args.tension))
    compression = None if args.compression == 'none' else args.compression
    path = write_recording(recording, args.out, compression=compression)
    print(f'wrote {path}: {recording.tension_stamps.size} tension samples, '
          f'{recording.tracker_stamps.size} tracker poses over '
          f'{stamps[-1] - stamps[0]:.1f} s')
    print(description)
    return 0
