#!/usr/bin/env python3
"""
Regenerate the shipped bags in bags/ deterministically (same bytes on every run).

- bags/table1: the seed paper's Table I, eight MEASURED static points;
- bags/soromox: the SoRoMoX tentacle's 14 MEASURED single-tendon cases (MIT licence) from
  two recording sessions, ../shared/data/soromox (session A) and its session_b/ (or
  --soromox DIR: any folder of that layout, e.g. other recordings of the arm: the cases are
  the rows of its identification.csv and of each session_<name>/identification.csv);
- bags/sweep_clean, bags/sweep_friction: SYNTHETIC two-minute sweeps from the digital twin.

Usage: ``python scripts/make_bags.py [--only NAME ...] [--out DIR]``.
"""
import argparse
import csv
import math
import os
import re
import shutil
import sys

import numpy as np

from softarm_model.analysis.recording import Recording
from softarm_model.bag import write_recording
from softarm_model.cli import main as softarm

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOROMOX = os.path.join(os.path.dirname(ROOT), 'shared', 'data', 'soromox')
SOROMOX_RATE_HZ = 50.0   # tensions at the tracker's (decimated) rate
SOROMOX_RAMP_S = 1.0     # linear ramp between cases; no tracker sample during it
START = 1767225600.0     # 2026-01-01T00:00:00Z; the paper gives no times, these are invented

# Table I of the seed paper, columns "Tension [N]", "x_exp [m]", "y_exp [m]", as printed.
TABLE_I = ((2.73, 0.1439, 0.0296),
           (3.47, 0.1409, 0.0343),
           (6.69, 0.1332, 0.0662),
           (6.94, 0.1324, 0.0629),
           (7.43, 0.1318, 0.0643),
           (7.93, 0.1252, 0.0671),
           (9.66, 0.1243, 0.0768),
           (10.90, 0.1210, 0.0800))
HOLD_MESSAGES = 11       # identical tension messages per point, 0.1 s apart (a 1 s hold)
POINT_SPACING_S = 2.0    # one point every 2 s; its tracker pose at the middle of the hold

SWEEPS = {
    'sweep_clean': ['--markers', '4', '--seed', '1'],
    'sweep_friction': ['--effect', 'tendon_friction=0.08', '--seed', '2'],
}
# Two minutes: 15 levels (0.5 to 10 N and back), 6 s holds, 2 s ramps; 100 Hz / 50 Hz.
SWEEP_ARGS = ['--profile', 'sweep', '--low', '0.5', '--high', '10', '--steps', '8',
              '--hold', '6', '--ramp', '2', '--tension-rate', '100', '--tracker-rate', '50',
              '--compression', 'zstd']


def table1_recording():
    """Return Table I as a Recording: each point a hold of tensions and one tracker pose."""
    table = np.asarray(TABLE_I)
    points = np.arange(len(table)) * POINT_SPACING_S
    offsets = np.arange(HOLD_MESSAGES) * 0.1
    tension_stamps = START + (points[:, None] + offsets[None, :]).ravel()
    tensions = np.zeros((tension_stamps.size, 2))
    tensions[:, 0] = np.repeat(table[:, 0], HOLD_MESSAGES)
    tip = np.zeros((len(table), 3))
    tip[:, :2] = table[:, 1:]
    return Recording(
        tension_stamps=tension_stamps, tensions=tensions,
        tracker_stamps=START + points + offsets[HOLD_MESSAGES // 2], tip=tip,
        tip_phi=np.full(len(table), np.nan), synthetic=False,
        description=('MEASURED: seed paper Table I, eight static points (tendon_1 tension, '
                     'magnetic-tracker tip x_exp, y_exp; tendon_2 slack). Stamps are '
                     'invented; orientation was not measured.'),
        metadata={'source': 'seed paper, Table I (x_exp, y_exp columns)',
                  'transcription': 'values as printed in Table I; T2 = 0 N, z = 0 m'})


def _read_csv(path, label_column=False):
    with open(path, newline='', encoding='utf-8') as stream:
        rows = list(csv.reader(stream))
    first = 1 if label_column else 0
    return rows[0], [row[0] for row in rows[1:]], np.array([r[first:] for r in rows[1:]], float)


SESSION_COLUMN = 'session'
FIRST_SESSION = 'session_a'     # the data folder's own cases, unless a session column says
RATE_TOLERANCE = 1e-3           # relative: case files of one session share a frame rate


def _read_index(path):
    """Return (header, cases, tension table, sessions or None) of an identification.csv."""
    with open(path, newline='', encoding='utf-8') as stream:
        rows = list(csv.reader(stream))
    header = rows[0]
    sessions = None
    if SESSION_COLUMN in header:
        at = header.index(SESSION_COLUMN)
        sessions = [row[at].strip() for row in rows[1:]]
        if not all(sessions):
            raise SystemExit(f'{path}: an empty {SESSION_COLUMN} in the session column')
        header = header[:at] + header[at + 1:]
        rows = [row[:at] + row[at + 1:] for row in rows]
    return header, [row[0] for row in rows[1:]], \
        np.array([r[1:] for r in rows[1:]], float), sessions


def _frame_rate(frames):
    """Return the median frame rate of a case file's t_s column [Hz]."""
    return 1.0 / float(np.median(np.diff(frames[:, 0]))) if frames.shape[0] > 1 else math.nan


def _check_one_session(folder, rates):
    """Stop with one line when a folder without a session column mixes frame rates."""
    known = {c: r for c, r in rates.items() if math.isfinite(r)}
    if not known:
        return
    low = min(known.values())
    if max(known.values()) <= low * (1.0 + RATE_TOLERANCE):
        return
    groups = {}
    for case, rate in known.items():
        key = next((g for g in groups if abs(rate - g) <= g * RATE_TOLERANCE), rate)
        groups.setdefault(key, []).append(case)
    listed = '; '.join(f'{rate:.2f} Hz: {", ".join(cases)}' for rate, cases in groups.items())
    raise SystemExit(f'{folder}/identification.csv: its cases mix sessions ({listed}) and it '
                     f'does not say which case is which: add a {SESSION_COLUMN} column or put '
                     f'each session in its own session_<name>/ folder')


def _folders(data_dir):
    """Return [(folder, default session)]: the data folder, then each session_<name>/."""
    out = [(data_dir, FIRST_SESSION)]
    for name in sorted(os.listdir(data_dir)):
        sub = os.path.join(data_dir, name)
        if re.fullmatch(r'session_\w+', name) and name != FIRST_SESSION and \
                os.path.isfile(os.path.join(sub, 'identification.csv')):
            out.append((sub, name))
    return out


def _read_cases(data_dir):
    """
    Return [(case, session, tensions, frames, marker numbers)] of every session's folder.

    A case's session is its row's ``session`` column when the index has one, else its
    folder's: ``session_a`` for the data folder, ``session_<name>`` for a subfolder. A folder
    without the column whose case files run at different frame rates mixes sessions: refused.
    """
    out, seen, marker_names, tension_header = [], set(), None, None
    for folder, default in _folders(data_dir):
        header, names, table, sessions = _read_index(os.path.join(folder, 'identification.csv'))
        # header[0] labels the case column, which the table leaves out.
        columns = [i - 1 for i, name in enumerate(header) if re.fullmatch(r'T\d+_N', name)]
        if not names or not columns:
            raise SystemExit(f'{folder}/identification.csv: no cases or no T<k>_N columns')
        tensions = [header[i + 1] for i in columns]
        if tension_header not in (None, tensions):
            raise SystemExit(f'{folder}/identification.csv: tensions {tensions}, the first '
                             f'folder has {tension_header}')
        tension_header = tensions
        rates = {}
        for row, case in enumerate(names):
            if case in seen:
                raise SystemExit(f'{folder}/identification.csv: case {case} is listed twice')
            seen.add(case)
            header, _, frames = _read_csv(os.path.join(folder, 'identification', case + '.csv'))
            matches = (re.fullmatch(r'm(\d+)_[xyz]_m', h) for h in header)
            found = sorted({m.group(1) for m in matches if m}, key=int)
            expected = ['t_s'] + [f'm{k}_{axis}_m' for k in found for axis in 'xyz']
            if header != expected or len(found) < 2:
                raise SystemExit(f'{case}.csv: expected t_s then m<k>_x_m, m<k>_y_m, m<k>_z_m '
                                 f'for two or more markers, got {header}')
            if marker_names not in (None, found):
                raise SystemExit(f'{case}.csv: markers {found}, the first case has '
                                 f'{marker_names}')
            marker_names = found
            rates[case] = _frame_rate(frames)
            out.append((case, sessions[row] if sessions else default, table[row, columns],
                        frames, found))
        if sessions is None:
            _check_one_session(folder, rates)
    return out


def soromox_recording(data_dir=SOROMOX):
    """
    Return the tentacle's static cases in ``data_dir`` as one Recording (MEASURED).

    The cases are the rows of ``identification.csv``, in its order, then those of each
    ``session_<name>/identification.csv`` (sorted by name), with their tensions (columns
    ``T<k>_N``) and their session (``_read_cases``); each case's frames are
    ``identification/<case>.csv`` of its folder (``t_s``, then ``m<k>_{x,y,z}_m``). Each
    case holds its commanded tensions (constant) over its frames; 1 s linear ramps join the
    cases. The tip tracker is the last marker, the others go on /tracker/markers (positions
    only). The metadata ``cases`` carry each case's ``session``.
    """
    found = _read_cases(data_dir)
    tension_t, tension_v, tracker_t, tip, markers, cases = [], [], [], [], [], []
    start, previous = START, None
    for case, session, level, frames, marker_names in found:
        if previous is not None:
            ramp = np.arange(1, int(SOROMOX_RAMP_S * SOROMOX_RATE_HZ)) / SOROMOX_RATE_HZ
            tension_t.append(start + ramp)
            tension_v.append(previous + np.outer(ramp / SOROMOX_RAMP_S, level - previous))
            start += SOROMOX_RAMP_S
        stamps = start + frames[:, 0]
        points = frames[:, 1:].reshape(-1, len(marker_names), 3)
        tension_t.append(stamps)
        tension_v.append(np.repeat(level[None, :], stamps.size, axis=0))
        tracker_t.append(stamps)
        tip.append(points[:, -1])
        markers.append(points[:, :-1])
        cases.append({'case': case, 'session': session, 'tensions_n': level.tolist(),
                      'start_s': round(float(stamps[0] - START), 6),
                      'end_s': round(float(stamps[-1] - START), 6)})
        start, previous = stamps[-1] + 1.0 / SOROMOX_RATE_HZ, level
    labels = [f'M{k}' for k in marker_names]
    sessions = list(dict.fromkeys(c['session'] for c in cases))
    tracker_stamps = np.concatenate(tracker_t)
    return Recording(
        tension_stamps=np.concatenate(tension_t), tensions=np.concatenate(tension_v),
        tracker_stamps=tracker_stamps, tip=np.concatenate(tip),
        tip_phi=np.full(tracker_stamps.size, np.nan),
        marker_stamps=tracker_stamps, markers=np.concatenate(markers), synthetic=False,
        description=('MEASURED: SoRoMoX soft tentacle (github.com/tud-phi/soromox, '
                     'paper_results/secVa_system_identification, commit 4f03054a; MIT '
                     f'licence, see LICENSE-soromox.txt), the {len(cases)} static '
                     f'identification cases from {len(sessions)} recording session'
                     f'{"s" if len(sessions) > 1 else ""} ({", ".join(sessions)}). Tensions '
                     'are the commanded values (file value / 0.0325). Tip tracker = '
                     f'{labels[-1]}, markers = {", ".join(labels[:-1])}; orientation was not '
                     'measured. Stamps are invented.'),
        metadata={'source': 'SoRoMoX, tud-phi/soromox @ 4f03054a, MIT licence',
                  'licence': 'MIT (Copyright (c) 2025-2026 SoRoMoX contributors)',
                  'frame': 'softarm_base: x_sa = -z, y_sa = x, z_sa = -y of the authors',
                  'tip_tracker': labels[-1], 'markers': labels[:-1],
                  'sessions': sessions, 'cases': cases})


def make(name, out_dir, soromox_dir=SOROMOX):
    """Write bag ``name`` into ``out_dir``; return its path."""
    path = os.path.join(out_dir, name)
    if name == 'table1':
        return write_recording(table1_recording(), path, compression='zstd')
    if name == 'soromox':
        if os.path.isdir(path):
            shutil.rmtree(path)     # the licence file beside the bag blocks an overwrite
        write_recording(soromox_recording(soromox_dir), path, compression='zstd')
        shutil.copyfile(os.path.join(soromox_dir, 'LICENSE-soromox.txt'),
                        os.path.join(path, 'LICENSE-soromox.txt'))
        return path
    code = softarm(['simulate', '--out', path, *SWEEP_ARGS, *SWEEPS[name],
                    '--description', f'bags/{name}, made by scripts/make_bags.py'])
    if code:
        raise SystemExit(f'softarm simulate failed for {name}')
    return path


def main(argv=None):
    """Regenerate the requested bags (default: all)."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    names = ['table1', 'soromox', *SWEEPS]
    parser.add_argument('--only', nargs='+', choices=names, default=names)
    parser.add_argument('--out', default=os.path.join(ROOT, 'bags'))
    parser.add_argument('--soromox', default=SOROMOX, metavar='DIR',
                        help='the SoRoMoX data folder (identification.csv, identification/, and '
                             'session_<name>/ of the same layout)')
    args = parser.parse_args(argv)
    for name in args.only:
        try:
            print(make(name, args.out, args.soromox))
        except (OSError, ValueError) as err:     # a missing or malformed data file
            raise SystemExit(f'make_bags {name}: {err}') from None
    return 0


if __name__ == '__main__':
    sys.exit(main())
