"""
Test tiers: ``pytest --fast`` (``scripts/test --fast``) leaves out the slow test files.

The full suite (no ``--fast``) stays the default and what CI runs. The fast tier is for
day-to-day work: about 2 minutes on 2 cores, and it still imports and exercises every
softarm_model module (test_fast_tier.py checks that). A new test file is in the fast tier
unless it is named in SLOW_FILES below; name it there when it takes more than ~10 s.
"""
import os

# Test files (names in test/) that only the full suite runs: processes, whole pipelines,
# Hypothesis sweeps; each takes seconds to minutes on 2 cores. Measure before adding one
# (pytest --durations=0): the tier must stay near 2 minutes.
SLOW_FILES = frozenset({
    'test_calibrate.py',
    'test_calibrate_cli.py',
    'test_cdr.py',
    'test_cli_inverse.py',
    'test_cli_solve.py',
    'test_controller_data.py',
    'test_discover.py',
    'test_discover3d_series.py',
    'test_discover_indistinguishable.py',
    'test_docs.py',
    'test_effect_registry.py',
    'test_example_controller.py',
    'test_fuzz.py',
    'test_fuzz_node.py',
    'test_live.py',
    'test_node_never_dies.py',
    'test_node_online.py',
    'test_node_online_parts.py',
    'test_node_params_roundtrip.py',
    'test_node_process.py',
    'test_node_signals.py',
    'test_online_targets.py',
    'test_outliers_in_time.py',
    'test_play.py',
    'test_progress.py',
    'test_registration3d.py',
    'test_reliability.py',
    'test_reliability_args.py',
    'test_reliability_cli.py',
    'test_reliability_files.py',
    'test_reliability_flips.py',
    'test_replay.py',
    'test_ros_route.py',
    'test_simulate3d.py',
    'test_soromox.py',
    'test_tf.py',
})


def pytest_addoption(parser):
    """Add ``--fast``."""
    parser.addoption('--fast', action='store_true', default=False,
                     help='the fast tier: leave out the slow test files (SLOW_FILES in '
                          'test/conftest.py)')


def pytest_ignore_collect(collection_path, config):
    """Under ``--fast``, do not collect (nor import) the files of SLOW_FILES."""
    if config.getoption('fast') and os.path.basename(str(collection_path)) in SLOW_FILES:
        return True
    return None
