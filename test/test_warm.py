"""``python -m softarm_model.warm`` (scripts/setup_env.sh) runs every kernel once and says so."""
from softarm_model import warm
from softarm_model.model import ArmParams


def test_warm_runs_the_planar_and_the_3d_kernels(capsys):
    """main() returns 0 and reports the time on stderr; warm() accepts a parameter set."""
    warm.warm(ArmParams())
    assert warm.main() == 0
    err = capsys.readouterr().err
    assert err.startswith('softarm: solver kernels compiled or loaded in ')
    assert err.endswith(' s\n')
