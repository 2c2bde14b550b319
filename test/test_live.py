"""The live feed (analysis/live.py): one input path for shape_node and replay --online."""
import numpy as np
from softarm_model.analysis.drift import Drift
from softarm_model.analysis.live import feed_recording, LiveFeed, marker_problem
from softarm_model.analysis.online import OnlineEstimator, track_recording
from softarm_model.analysis.recording import predict
from softarm_model.analysis.simulate import controller_profile, Noise, simulate
from softarm_model.model import ArmParams
from softarm_model.model.scalars import select

SIGMA = 5e-4


def _recording(duration=20.0, seed=4, end=1.15):
    params = ArmParams()
    stamps, tensions = controller_profile(duration, 1.0, 10.0, seed=seed, tendons=2)
    drift = [Drift(select(params, ['ei_scale'])[0], 1.0, end)]
    return params, simulate(params, stamps, tensions, noise=Noise(tracker_m=SIGMA), seed=seed,
                            drift=drift)


def _messages(recording, rng, jitter_s=0.0):
    """Return the recording as the node hears it: tensions, then tracker poses delayed."""
    events = [(t, 0, i) for i, t in enumerate(recording.tension_stamps)]
    events += [(t + rng.uniform(0.0, jitter_s), 1, i)
               for i, t in enumerate(recording.tracker_stamps)]
    return sorted(events)


def test_feed_equals_the_offline_estimator():
    """The feed over a recording reproduces track_recording (predict's alignment)."""
    params, recording = _recording()
    prediction = predict(params, recording)
    offline = track_recording(OnlineEstimator(params, ['ei_scale'], sigma_m=SIGMA), recording,
                              prediction)
    feed = LiveFeed(params, ['ei_scale'], sigma_m=SIGMA)
    run = feed_recording(feed, recording, np.flatnonzero(prediction.valid))
    np.testing.assert_array_equal(run.stamps, offline.stamps)
    np.testing.assert_allclose(run.estimates, offline.estimates, rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.residual, offline.residual, rtol=0, atol=1e-12)
    assert run.counts == offline.counts


def test_message_by_message_equals_offline():
    """Fed message by message, tracker poses arriving late or early, the same estimates."""
    params, recording = _recording()
    offline = feed_recording(LiveFeed(params, ['ei_scale'], sigma_m=SIGMA), recording)
    feed = LiveFeed(params, ['ei_scale'], sigma_m=SIGMA)
    steps = []
    for _, kind, i in _messages(recording, np.random.default_rng(1), jitter_s=0.3):
        if kind == 0:
            ready = feed.tension(recording.tension_stamps[i], recording.tensions[i])
        else:
            ready = feed.sample(recording.tracker_stamps[i], recording.tip[i])
        steps += [feed.step(a) for a in ready]
    stamps = np.array([s.stamp for s in steps])
    order = np.argsort(stamps, kind='stable')
    np.testing.assert_array_equal(stamps[order], offline.stamps)
    # Late poses are stepped in arrival order; without reordering they match exactly.
    feed = LiveFeed(params, ['ei_scale'], sigma_m=SIGMA)
    steps = []
    for _, kind, i in _messages(recording, np.random.default_rng(1)):
        ready = feed.tension(recording.tension_stamps[i], recording.tensions[i]) if kind == 0 \
            else feed.sample(recording.tracker_stamps[i], recording.tip[i])
        steps += [feed.step(a) for a in ready]
    np.testing.assert_allclose([s.estimate for s in steps], offline.estimates, rtol=0,
                               atol=1e-12)
    assert feed.estimator.estimates() == offline.final


def test_rules_count_each_reason_and_leave_the_estimate():
    """frame, NaN, duplicate, stale, future and spike are rejected and counted."""
    params, recording = _recording(duration=4.0)
    feed = LiveFeed(params, ['ei_scale'], sigma_m=SIGMA, max_age_s=0.5)
    for t, tensions in zip(recording.tension_stamps, recording.tensions):
        feed.tension(t, tensions)
    newest = recording.tension_stamps[-1]
    i = int(np.searchsorted(recording.tracker_stamps, newest - 0.2))
    t, tip = recording.tracker_stamps[i], recording.tip[i]
    prior = feed.estimator.estimates()
    assert feed.sample(t, tip, frame_ok=False) == []
    assert feed.sample(t, [np.nan, 0, 0]) == []
    assert feed.sample(newest - 2.0, tip) == []                 # older than max_age_s
    assert feed.sample(recording.tension_stamps[0] - 1.0, tip) == []
    assert feed.sample(newest + 5.0, tip) == []                 # beyond the tolerance
    assert len(feed.sample(t, tip)) == 1
    assert feed.sample(t, tip) == []                            # the same again
    step = feed.step(feed.sample(t + 1e-3, tip + [0.05, 0.05, 0.0])[0])
    assert step.reason == 'gated' and not step.accepted
    assert feed.estimator.estimates() == prior
    assert feed.rejected == {'frame': 1, 'non_finite': 1, 'marker_count': 0, 'duplicate': 1,
                             'stale': 2, 'future': 1, 'spike': 1}
    # A sample a little ahead of the tensions waits until one covers it.
    assert feed.sample(newest + 0.01, tip) == []
    assert len(feed.tension(newest + 0.02, recording.tensions[-1])) == 1


def test_marker_count_and_scorer_without_parameters():
    """A wrong marker count is one line naming both; no parameters: residual and health."""
    params, recording = _recording(duration=4.0, end=1.0)
    feed = LiveFeed(params, (), sigma_m=SIGMA)
    assert feed.names == ()
    for t, tensions in zip(recording.tension_stamps, recording.tensions):
        feed.tension(t, tensions)
    t = recording.tracker_stamps[-5]
    ready = feed.sample(t, recording.tip[-5], markers=np.zeros((2, 3)))
    assert feed.rejected['marker_count'] == 1 and len(ready) == 1
    assert feed.problem == marker_problem(2, 0) and '2 markers' in feed.problem and \
        'have 0' in feed.problem
    step = feed.step(ready[0])
    assert step.reason == 'scored' and np.all(np.isfinite(step.residual))
    assert np.linalg.norm(step.residual) < 0.01
