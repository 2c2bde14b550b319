"""The measured SoRoMoX tentacle: replay, calibrate and discover on a static 3-D bag."""
import dataclasses
import json
import os

import numpy as np
import pytest

from softarm_model.analysis import cases as static
from softarm_model.analysis.recording import Recording
from softarm_model.bag import read_recording
from softarm_model.cli import main
from softarm_model.model import load_params, save_params, solve

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BAG = os.path.join(ROOT, 'bags', 'soromox')
PARAMS = os.path.join(ROOT, 'config', 'soromox.yaml')


def _replay(out, params=PARAMS, *extra):
    code = main(['replay', BAG, '--params', str(params), '--out', str(out), *extra])
    with open(os.path.join(out, 'replay.json'), encoding='utf-8') as stream:
        return code, json.load(stream)


def test_replay_reports_every_marker_in_params_order(tmp_path):
    """Per-marker errors: params order, M4 the tip tracker, figures recomputed by hand."""
    code, report = _replay(tmp_path / 'r')
    assert code == 0
    params = load_params(PARAMS)
    names = [m['name'] for m in report['markers_error_m']]
    assert names == [m.name for m in params.markers] == ['M1', 'M2', 'M3', 'M4']
    tip = report['markers_error_m'][-1]
    for key in ('mean', 'rms', 'max'):
        assert tip[key] == report['tip_error_m'][key]
    # Recompute M1..M3 independently: one solve per case at its constant tensions.
    recording, _ = read_recording(BAG, tendon_names=params.tendon_names)
    errors = [[], [], []]
    for name, idx in static.case_index(recording):
        case = next(c for c in recording.metadata['cases'] if c['case'] == name)
        result = solve(params, np.array(case['tensions_n']))
        for j in range(3):
            errors[j].append(np.linalg.norm(recording.markers[idx, j] - result.markers[j],
                                            axis=-1))
    # Replay's batch warm-starts; a cold single solve converges to the same shape within
    # the shooting tolerance (the soft arm: a few micrometres).
    for j in range(3):
        e = np.concatenate(errors[j])
        got = report['markers_error_m'][j]
        assert got['mean'] == pytest.approx(e.mean(), abs=1e-5)
        assert got['rms'] == pytest.approx(np.sqrt(np.mean(e ** 2)), abs=1e-5)
        assert got['max'] == pytest.approx(e.max(), abs=1e-5)
    # The authors' uncalibrated-material anchor: the tip is far off before calibration.
    assert tip['mean'] > 0.03
    msgs = report['messages']
    assert msgs['used'] + sum(msgs['rejected'].values()) == msgs['read']
    # Motion capture: no sample is a tracker fault, and the gaps between cases are by design.
    assert msgs['rejected'] == {} and report['tracker_faults']['outliers'] == 0
    assert report['tracker_faults']['dropouts'] == []
    for topic in msgs['topics'].values():
        assert topic['used'] + sum(topic['rejected'].values()) == topic['read']
    assert any(p.endswith('body_shapes.png') and os.path.getsize(p) > 10_000
               for p in report['outputs']['plots'])


def _params_file(tmp_path, **changes):
    params = load_params(PARAMS).replace(**changes)
    path = tmp_path / 'p.yaml'
    save_params(params, str(path))
    return path


def test_marker_count_mismatch_is_one_clear_line(tmp_path, capsys):
    params = load_params(PARAMS)
    path = _params_file(tmp_path, markers=params.markers[1:])
    assert main(['replay', BAG, '--params', str(path), '--out', str(tmp_path / 'o'),
                 '--no-plots']) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'the bag has 4 markers' in err[0] and \
        'the params define 3' in err[0]


def test_marker_beyond_the_arm_is_refused(tmp_path, capsys):
    text = open(PARAMS, encoding='utf-8').read().replace('M4: {s: 0.36,', 'M4: {s: 0.40,')
    path = tmp_path / 'far.yaml'
    path.write_text(text)
    assert main(['replay', BAG, '--params', str(path), '--out', str(tmp_path / 'o')]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'marker_points.M4.s = 0.4 m lies beyond the arm' in err[0]


def test_calibrated_params_round_trip_through_replay(tmp_path):
    """Calibrate writes a file replay and the loader take as is; the errors agree (1e-9)."""
    out = tmp_path / 'cal.yaml'
    assert main(['calibrate', BAG, '--params', PARAMS, '--out', str(out)]) == 0
    with open(tmp_path / 'calibration.json', encoding='utf-8') as stream:
        report = json.load(stream)
    fitted = load_params(str(out))
    assert fitted.body.ei_law[0] == pytest.approx(report['parameters']['ei_slope']['value'])
    msgs = report['messages']       # the same account as replay's: nothing lost, nothing hidden
    assert msgs['used'] + sum(msgs['rejected'].values()) == msgs['read'] > 7000
    code, replayed = _replay(tmp_path / 'r', out, '--no-plots')
    assert code == 0
    for mine, theirs in zip(report['replay_error_m'], replayed['markers_error_m']):
        assert mine['name'] == theirs['name']
        for key in ('mean', 'rms', 'max'):
            assert mine[key] == pytest.approx(theirs[key], abs=1e-9)
    # The case fit and replay see the same data: every marker within 0.5 mm.
    for case_fit, theirs in zip(report['fitted_error_m'], replayed['markers_error_m']):
        assert case_fit['mean'] == pytest.approx(theirs['mean'], abs=5e-4)
    start = [m['mean'] for m in report['start_error_m']]
    held = [m['mean'] for m in report['heldout_error_m']]
    assert held[-1] < 0.5 * start[-1]          # the tip, held out, at least halves


def test_a_gap_inside_a_case_is_still_a_dropout():
    """Between cases a gap is by design; inside a case it is reported."""
    from softarm_model.analysis.robust import dropouts, dropouts_within_cases
    stamps = np.concatenate([np.arange(0.0, 2.0, 0.02), np.arange(3.0, 5.0, 0.02),
                             np.arange(5.6, 6.0, 0.02)])
    cases = [{'case': 'a', 'start_s': 0.0, 'end_s': 2.0},
             {'case': 'b', 'start_s': 3.0, 'end_s': 6.0}]
    recording = Recording(stamps, np.zeros((stamps.size, 2)), stamps,
                          np.zeros((stamps.size, 3)), np.zeros(stamps.size),
                          metadata={'cases': cases})
    gaps = dropouts(stamps)
    assert len(gaps) == 2
    kept = dropouts_within_cases(recording, gaps)
    assert [round(g['start_s'], 2) for g in kept] == [4.98]


def _cases(recording):
    params = load_params(PARAMS)
    return params, static.static_cases(recording, params)


def test_heldout_prediction_ignores_the_case_own_data():
    """Perturbing case k's markers changes no held-out prediction of k, but others' fits."""
    recording, _ = read_recording(BAG, tendon_names=load_params(PARAMS).tendon_names)
    params, cases = _cases(recording)
    fitter = static.Fitter(params, cases, ('ei_scale',))
    values, _ = fitter.fit_all()
    held, folds = fitter.heldout(values)
    k = 2
    moved = list(cases)
    shift = np.array([0.0, 0.03, -0.02])
    moved[k] = dataclasses.replace(cases[k], samples=cases[k].samples + shift,
                                   mean=cases[k].mean + shift)
    other = static.Fitter(params, moved, ('ei_scale',))
    held2, folds2 = other.heldout(values)
    assert np.max(np.abs(held2[k] - held[k])) < 1e-12
    assert folds2[k] == pytest.approx(folds[k], abs=1e-12)
    assert np.max(np.abs(np.delete(folds2 - folds, k))) > 1e-4


def _synthetic(truth, seed=0, noise=2e-4):
    """Return a static recording of ``truth`` at the eight SoRoMoX tension cases (SYNTHETIC)."""
    rng = np.random.default_rng(seed)
    levels = [3.076923, 4.615385, 6.153846, 7.692308]
    tensions = [(t, 0.0) for t in levels] + [(0.0, t) for t in levels]
    points = static.predict_cases(truth, np.array(tensions))
    n, rate = 20, 50.0
    stamps, values, tip, markers, meta = [], [], [], [], []
    for i, (t, p) in enumerate(zip(tensions, points)):
        s = 2.0 * i + np.arange(n) / rate
        stamps.append(s)
        values.append(np.tile(t, (n, 1)))
        sample = p + rng.normal(0.0, noise, (n,) + p.shape)
        tip.append(sample[:, -1])
        markers.append(sample[:, :-1])
        meta.append({'case': f'c{i}', 'tensions_n': list(t), 'start_s': float(s[0]),
                     'end_s': float(s[-1])})
    stamps = np.concatenate(stamps)
    return Recording(stamps, np.concatenate(values), stamps, np.concatenate(tip),
                     np.zeros(stamps.size), stamps, np.concatenate(markers), synthetic=True,
                     metadata={'cases': meta})


def _spiked(recording, fraction, seed=3):
    """Return ``recording`` with 5-30 mm spikes on ``fraction`` of its tracker samples."""
    rng = np.random.default_rng(seed)
    hit = rng.random(recording.tip.shape[0]) < fraction
    jump = rng.uniform(0.005, 0.03, (int(hit.sum()), 1)) * \
        rng.choice([-1.0, 1.0], (int(hit.sum()), 3))
    tip, markers = recording.tip.copy(), recording.markers.copy()
    tip[hit] += jump
    markers[hit] += jump[:, None]
    return dataclasses.replace(recording, tip=tip, markers=markers), int(hit.sum())


def test_static_cases_drop_tracker_spikes_by_the_robust_rule():
    """1 % spikes: every one excluded and counted, the case means as without them."""
    truth = _calibrated()
    clean = _synthetic(truth)
    spiked, hits = _spiked(clean, 0.02)
    assert hits > 0
    cases = static.static_cases(spiked, truth)
    assert sum(c.outliers for c in cases) == hits
    for mine, theirs in zip(cases, static.static_cases(clean, truth)):
        assert np.max(np.abs(mine.mean - theirs.mean)) < 1e-4
    _, report = static.calibrate_cases(spiked, truth, knobs=('ei_scale',))
    assert report['rejected'] == {'outlier': hits}


def test_static_cases_refuse_a_tracker_mostly_off():
    """More than 20 % outliers is an error naming the fraction and the tracker frame."""
    truth = _calibrated()
    spiked, _ = _spiked(_synthetic(truth), 0.3)
    with pytest.raises(ValueError, match=r'% of the tracker samples are outliers .*tracker '
                                         r'frame'):
        static.static_cases(spiked, truth)


def _calibrated():
    """Return the tentacle near its calibration (stiffer material, softer EI rising with T)."""
    params = load_params(PARAMS)
    body = dataclasses.replace(params.body, youngs_modulus=2.5 * params.body.youngs_modulus,
                               ei_law=(0.11, 1.0))
    return params.replace(body=body, ei_scale=0.26)


def _with_tendon(params, index, **fields):
    """Return ``params`` with tendon ``index`` changed by ``fields`` (gain, bias, ...)."""
    tendons = list(params.tendons)
    tendons[index] = dataclasses.replace(tendons[index], **fields)
    return params.replace(tendons=tuple(tendons))


def test_tendon_gain_is_not_claimed_on_a_symmetric_arm():
    """Null safety: two identical tendons, noise only; the gain is tried and refused."""
    truth = _calibrated()
    _, report = static.discover_cases(_synthetic(truth), truth, knobs=('ei_scale',),
                                      effects=['tendon_gain'], max_effects=1)
    trial = report['rounds'][0][0]
    assert trial['effect'] == 'gain.tendon_2' and not trial['claimed']
    assert report['selected_effects'] == []


@pytest.mark.parametrize('effect, index, field, value, tolerance', [
    ('tendon_gain', 1, 'gain', 1.15, 0.01),    # a 15 % stronger tendon_2, within 1 %
    ('tendon_bias', 0, 'bias', 0.4, 0.03),     # 0.4 N lost on tendon_1 only, within 0.03 N
])
def test_per_tendon_effect_is_found_when_real(effect, index, field, value, tolerance):
    """A per-tendon effect in the data is claimed on that tendon and estimated closely."""
    base = _calibrated()
    truth = _with_tendon(base, index, **{field: value})
    _, report = static.discover_cases(_synthetic(truth), base, knobs=('ei_scale',),
                                      effects=[effect], max_effects=1)
    chosen = report['selected_effects']
    assert [c['effect'] for c in chosen] == [f'{field}.tendon_{index + 1}']
    assert chosen[0]['estimate'] == pytest.approx(value, abs=tolerance)
    after = report['after_heldout_error_m'][-1]['mean']
    assert after < 0.5 * report['before_heldout_error_m'][-1]['mean']


def test_tendon_bias_is_exactly_a_lower_tension_on_that_tendon():
    """Tendon.bias b: the solve at T equals the solve at max(T - b, 0) on that tendon."""
    base = _calibrated()
    biased = _with_tendon(base, 0, bias=0.4)
    tensions = np.array([[3.0, 0.0], [0.3, 2.0], [5.0, 1.0]])
    got = solve(biased, tensions)
    want = solve(base, np.array([[2.6, 0.0], [0.0, 2.0], [4.6, 1.0]]))
    assert np.max(np.abs(got.sensor - want.sensor)) < 1e-12


def test_tendon_bias_round_trips_through_the_params_file(tmp_path):
    """tendons.<name>.bias is written when set and read back; unset, it is not written."""
    base = _calibrated()
    biased = _with_tendon(base, 0, bias=0.3)
    save_params(biased, tmp_path / 'b.yaml')
    assert load_params(tmp_path / 'b.yaml').tendons[0].bias == 0.3
    save_params(base, tmp_path / 'n.yaml')
    assert ' bias:' not in (tmp_path / 'n.yaml').read_text()
    assert ' bias:' in (tmp_path / 'b.yaml').read_text()


def test_tendon_bias_is_not_claimed_on_a_symmetric_arm():
    """Null safety: no bias in the data; both tendons' biases are tried and refused."""
    truth = _calibrated()
    _, report = static.discover_cases(_synthetic(truth), truth, knobs=('ei_scale',),
                                      effects=['tendon_bias'], max_effects=1)
    assert sorted(t['effect'] for t in report['rounds'][0]) == \
        ['bias.tendon_1', 'bias.tendon_2']
    assert not any(t['claimed'] for t in report['rounds'][0])
    assert report['selected_effects'] == []


def test_predict_takes_n_tendons_from_the_params():
    """Three tendons (i_support_3t): predict gives solve's 3-D sensor; 2 columns refused."""
    from softarm_model.analysis.recording import predict
    params = load_params(os.path.join(ROOT, 'config', 'i_support_3t.yaml'))
    stamps = np.arange(5) * 0.02
    tensions = np.array([[1.0, 0.0, 0.0], [2.0, 0.5, 0.0], [0.0, 3.0, 1.0], [0.5, 0.5, 4.0],
                         [2.0, 2.0, 2.0]])
    recording = Recording(stamps, tensions, stamps, np.zeros((5, 3)), np.zeros(5))
    got = predict(params, recording)
    want = solve(params, tensions)
    assert got.valid.all()
    assert np.max(np.abs(got.sensor - want.sensor)) < 1e-9
    assert np.ptp(got.sensor[:, 2]) > 1e-3          # out of the x-y plane
    two = Recording(stamps, tensions[:, :2], stamps, np.zeros((5, 3)), np.zeros(5))
    with pytest.raises(ValueError, match='2 tensions per sample, the params 3 tendons'):
        predict(params, two)


# Sessions (issue 25): the markers were re-attached between the two recording sessions.
def test_static_cases_carry_their_session():
    """The shipped bag: 8 session A cases, then 6 session B; each Case names its session."""
    recording, _ = read_recording(BAG, tendon_names=load_params(PARAMS).tendon_names)
    params, cases = _cases(recording)
    assert [c.session for c in cases] == ['session_a'] * 8 + ['session_b'] * 6
    table = static.candidate_knobs(params, sessions=['session_a', 'session_b'])
    mounts = sorted(k for k in table if k.startswith('axial_m.'))
    assert mounts == [f'axial_m.{m}.{s}' for m in ('M1', 'M2', 'M3')
                      for s in ('session_a', 'session_b')]
    # The mechanics stay shared: one tendon bias per tendon, not one per session.
    assert 'bias.tendon_1' in table and not any(k.startswith('bias.') and 'session' in k
                                                for k in table)
    # One session: the knobs keep their names (a one-session bag reports as before).
    assert 'axial_m.M1' in static.candidate_knobs(params, sessions=['session_a'])


def test_a_session_b_mount_leaves_session_a_bit_identical():
    """A session_b mount moves session B's marker only; every session A point is the same."""
    recording, _ = read_recording(BAG, tendon_names=load_params(PARAMS).tendon_names)
    params, cases = _cases(recording)
    table = static.candidate_knobs(params, effects=['marker_mount'],
                                   sessions=['session_a', 'session_b'])
    knobs = ('ei_scale', 'axial_m.M1.session_b')
    a = np.array([c.session == 'session_a' for c in cases])
    rows = np.arange(len(cases))
    # Fresh fitters: no cached batch shared between the two predictions.
    still = static.Fitter(params, cases, knobs, table).predict([0.0, 0.0], rows)
    moved = static.Fitter(params, cases, knobs, table).predict([0.0, 0.012], rows)
    assert np.array_equal(still[a], moved[a])
    # In session B the M1 mount moves M1 by its 12 mm (along the section axis), nothing else.
    shift = np.linalg.norm(moved[~a, 0] - still[~a, 0], axis=-1)
    assert shift == pytest.approx(np.full(shift.size, 0.012), abs=1e-9)
    assert np.array_equal(still[~a, 1:], moved[~a, 1:])
    # Fitted on session A's cases alone, the session B knob is not touched.
    fitter = static.Fitter(params, cases, knobs, table)
    values, _ = fitter.fit(np.flatnonzero(a), [0.0, 0.005])
    assert values[1] == 0.005 and values[0] != 0.0
    # ... and the params of session A do not carry it, those of session B do.
    assert fitter.params_for(values, 'session_a').markers[0].offset[0] == 0.0
    assert fitter.params_for(values).markers[0].offset[0] == 0.005


def _two_sessions(truth_a, truth_b, seed=0, noise=2e-4):
    """Return a static recording: the 8 levels in session_a (truth_a), 6 others in session_b."""
    rng = np.random.default_rng(seed)
    levels_a = [3.076923, 4.615385, 6.153846, 7.692308]
    levels_b = [1.538462, 3.692308, 5.538462]
    plan = [('session_a', truth_a, [(t, 0.0) for t in levels_a] + [(0.0, t) for t in levels_a]),
            ('session_b', truth_b, [(t, 0.0) for t in levels_b] + [(0.0, t) for t in levels_b])]
    n, rate = 20, 50.0
    stamps, values, tip, markers, meta = [], [], [], [], []
    for session, truth, tensions in plan:
        for t, p in zip(tensions, static.predict_cases(truth, np.array(tensions))):
            s = 2.0 * len(meta) + np.arange(n) / rate
            stamps.append(s)
            values.append(np.tile(t, (n, 1)))
            sample = p + rng.normal(0.0, noise, (n,) + p.shape)
            tip.append(sample[:, -1])
            markers.append(sample[:, :-1])
            meta.append({'case': f'c{len(meta)}', 'session': session, 'tensions_n': list(t),
                         'start_s': float(s[0]), 'end_s': float(s[-1])})
    stamps = np.concatenate(stamps)
    return Recording(stamps, np.concatenate(values), stamps, np.concatenate(tip),
                     np.zeros(stamps.size), stamps, np.concatenate(markers), synthetic=True,
                     metadata={'cases': meta})


def _mounted(params, marker, axial):
    markers = list(params.markers)
    markers[marker] = dataclasses.replace(markers[marker],
                                          offset=(axial,) + tuple(markers[marker].offset[1:]))
    return params.replace(markers=tuple(markers))


def test_cross_session_figures_judge_the_unseen_session():
    """
    SYNTHETIC: M1 re-mounted 8 mm between sessions; fitted on A, judged on B.

    The shipped route carries A's fitted mount to B (8 mm off there); with the file's mount
    (right for B) M1 is at the noise. The shared body carries over: the tip at the noise.
    """
    from softarm_model.analysis.cases.sessions import cross_session, session_names
    truth = _calibrated()
    recording = _two_sessions(_mounted(truth, 0, 0.008), truth)
    assert session_names(recording) == ['session_a', 'session_b']
    report = cross_session(recording, truth, 'session_a', 'session_b',
                           effects=['marker_mount'], max_effects=1)
    assert [e['effect'] for e in report['selected_effects']] == ['axial_m.M1']
    assert report['selected_effects'][0]['estimate'] == pytest.approx(0.008, abs=5e-4)
    carried = {m['name']: m['mean'] for m in report['heldout_error_m']}
    remounted = {m['name']: m['mean'] for m in report['file_mounts_error_m']}
    assert len(report['test_cases']) == 6 and len(report['heldout_per_case_m']) == 6
    assert carried['M4'] < 1e-3 and remounted['M1'] < 1e-3     # noise: 0.35 mm in 3-D
    assert carried['M1'] == pytest.approx(0.008, abs=1e-3)      # A's mount, 8 mm off
    assert carried['M4'] == remounted['M4']                     # the tip has no mount
    with pytest.raises(ValueError, match="no case of session 'session_c'"):
        cross_session(recording, truth, 'session_c', 'session_b')


def test_discover_fits_a_mount_per_session():
    """SYNTHETIC: M1 shifted in session B only; discover claims it for session_b, named so."""
    truth = _calibrated()
    recording = _two_sessions(truth, _mounted(truth, 0, 0.008))
    updated, report = static.discover_cases(recording, truth, knobs=('ei_scale',),
                                            effects=['marker_mount'], max_effects=1)
    chosen = report['selected_effects']
    assert [(c['effect'], c['session']) for c in chosen] == \
        [('axial_m.M1.session_b', 'session_b')]
    assert chosen[0]['estimate'] == pytest.approx(0.008, abs=5e-4)
    trial = next(t for t in report['rounds'][0] if t['effect'] == 'axial_m.M1.session_a')
    assert not trial['claimed'] and trial['session'] == 'session_a'
    # Judged only on the cases it moves: session B's six.
    claimed = next(t for t in report['rounds'][0] if t['claimed'])
    assert claimed['cases_affected'] == 6
    assert report['params_session'] == 'session_b'
    assert updated.markers[0].offset[0] == pytest.approx(0.008, abs=5e-4)


def test_mount_screen_in_closed_form_equals_the_iterative_fit():
    """A mount is linear in its offset: the closed-form screen is the least-squares optimum."""
    from softarm_model.analysis.cases import discover as found
    truth = _calibrated()
    recording = _two_sessions(truth, _mounted(truth, 0, 0.008))
    cases = static.static_cases(recording, truth)
    table = static.candidate_knobs(truth, effects=['marker_mount'],
                                   sessions=['session_a', 'session_b'])
    fixed = [{'ei_scale': 0.01}] * len(cases)
    names = ['axial_m.M1.session_b', 'axial_m.M2.session_a']
    fast = found._screen_mounts(truth, fixed, cases, names, table)
    for name in names:
        for k in (0, 9):                    # a session A case, a session B case held out
            slow = found._screen(truth, fixed, cases, (name,), table, only=k)[k]
            assert np.max(np.abs(fast[name][k] - slow)) < 2e-5, (name, k)
    # Held out in session A, a session B mount leaves the prediction where it was.
    base = static.Fitter(truth, cases, ('ei_scale',)).predict([0.01], [0, 9])
    assert np.array_equal(fast['axial_m.M1.session_b'][0], base[0])
    # ... and in session B it takes M1 from the 8 mm shift to the noise.
    before = np.linalg.norm(base[1, 0] - cases[9].mean[0])
    after = np.linalg.norm(fast['axial_m.M1.session_b'][9, 0] - cases[9].mean[0])
    assert before > 6e-3 and after < 1e-3
