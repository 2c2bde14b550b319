"""Misattribution guard (issue 13): models the held-out data cannot tell apart are named."""
import json

import numpy as np
import pytest

from softarm_model.analysis.discover import discover
from softarm_model.analysis.discover.fitting import bound_state
from softarm_model.analysis.simulate import antagonistic_profile, controller_profile, Noise, \
    simulate
from softarm_model.bag import write_recording
from softarm_model.cli import main
from softarm_model.commands.discover import report_dict
from softarm_model.model import ArmParams, EFFECTS

NOISE = Noise(tracker_m=0.0007, tension_n=0.04, jitter_s=0.001)
SCREENED = ['tip_payload', 'stiffness_scale', 'sensor_offset', 'tension_offset']


def _recording(stamps, tensions, seed):
    truth = EFFECTS['tip_payload'].apply(ArmParams(), 0.01)
    return simulate(truth, stamps, tensions, noise=NOISE, seed=seed)


def test_payload_and_stiffness_named_indistinguishable_on_a_smooth_trajectory(tmp_path,
                                                                              capsys):
    """
    A 10 g payload on 60 s of smooth two-tendon data: a 3.2 % stiffer arm mimics it.

    On the 2-minute benchmark recording, noiseless, the stiffness leaves 0.04 mm RMS of
    the payload's 0.52 mm (docs/discover.md), under a 1.2 mm floor: both are named.
    """
    bag = str(tmp_path / 'payload')
    write_recording(_recording(*controller_profile(60.0, low=1.0, high=8.0, seed=0), 0), bag)
    out = tmp_path / 'd'
    assert main(['discover', bag, '--out', str(out), '--no-plots',
                 '--effects', ','.join(SCREENED)]) == 0
    text = capsys.readouterr().out
    assert 'do not tell the selected tip_payload from stiffness_scale' in text
    report = json.loads((out / 'report.json').read_text())
    names = [e['name'] for e in report['selected_effects']]
    assert names == ['tip_payload']
    payload = report['selected_effects'][0]
    assert payload['parameters']['mass_kg'] == pytest.approx(0.01, rel=0.05)
    # 10 g is far from the 0.3 kg bound; the floor at 0 (the neutral value) does not count.
    assert payload['near_bound'] == [] and 'bound_note' not in payload
    alike = report['verdict']['indistinguishable']
    assert alike['selected'] == ['tip_payload']
    assert [a['effects'] for a in alike['alternatives']] == [['stiffness_scale']]
    assert alike['alternatives'][0]['paired_z'] < 2.0
    # The stand-in's own fit is reported: a stiffer arm, by about the payload's moment.
    stiff, = [c for c in report['candidates'] if c['name'] == 'stiffness_scale']
    assert stiff['claimable'] and 1.02 < stiff['parameters']['ei_scale'] < 1.045
    assert stiff['heldout_rmse_m'] == pytest.approx(report['after']['heldout_rmse_m'],
                                                    rel=0.002)
    assert 'do not tell' in (out / 'report.md').read_text()


def test_payload_alone_on_staircases_names_nothing_else():
    """On antagonistic staircases the lever arm of each hold separates payload from EI."""
    stamps, tensions = antagonistic_profile(high=8.0, pretension=1.0, steps=4, hold_s=3.0,
                                            ramp_s=1.0)
    report = report_dict(discover(_recording(stamps, tensions, 3), ArmParams(),
                                  effects=SCREENED))
    assert [e['name'] for e in report['selected_effects']] == ['tip_payload']
    assert report['selected_effects'][0]['parameters']['mass_kg'] == \
        pytest.approx(0.01, rel=0.05)
    assert 'indistinguishable' not in report['verdict']
    stiff, = [c for c in report['candidates'] if c['name'] == 'stiffness_scale']
    assert np.sqrt(stiff['heldout_rmse_m'] ** 2 - report['after']['heldout_rmse_m'] ** 2) > \
        5e-5


def test_bound_state_ignores_a_bound_that_is_the_neutral_value():
    """Payload (0, 0.3) kg: 10 g is not near a bound; 0.29 kg is; a tilt at -0.35 is 'at'."""
    assert bound_state(0.01, 0.0, 0.3, 0.0) is None
    assert bound_state(0.29, 0.0, 0.3, 0.0) == 'near'
    assert bound_state(-0.35, -0.35, 0.35, 0.0) == 'at'
    assert bound_state(0.0, 0.0, 0.3, 0.0) is None
    # stiffness_scale (0.5, 2.0), neutral 1: both bounds count.
    assert bound_state(0.52, 0.5, 2.0, 1.0) == 'near' and bound_state(1.05, 0.5, 2.0, 1.0) is None
