"""Constants once: every contract name is spelled in ``softarm_model/names.py`` only."""
import pathlib

from softarm_model import names

PACKAGE = pathlib.Path(names.__file__).parent


def _contract_names():
    values = []
    for key, value in vars(names).items():
        if key.isupper():
            values.extend(value if isinstance(value, tuple) else [value])
    # A plain word ('shape') is also a report key; only compound names are checked.
    return [v for v in values if '_' in v or '/' in v]


def test_no_module_spells_a_contract_name_again():
    spelled = []
    for path in PACKAGE.rglob('*.py'):
        if path.name == 'names.py':
            continue
        text = path.read_text(encoding='utf-8')
        for value in _contract_names():
            for quote in ("'", '"'):
                if f'{quote}{value}{quote}' in text:
                    spelled.append(f'{path.relative_to(PACKAGE)}: {value}')
    assert not spelled, spelled


def test_the_names_are_the_contract_ones():
    assert names.NODE_NAME == 'softarm_shape' and names.BASE_FRAME == 'softarm_base'
    assert names.TENDON_NAMES == ('tendon_1', 'tendon_2')
    assert names.TENSIONS == '/softarm/' + names.NODE_TENSIONS
    assert names.TIP_POSE == '/softarm/' + names.NODE_TIP_POSE
    assert names.SHAPE == '/softarm/' + names.NODE_SHAPE
