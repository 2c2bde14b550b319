"""Discovery stage 4: the verdict, is what remains measurement noise."""
from dataclasses import dataclass, replace as dataclasses_replace
import enum
import math

import numpy as np

from softarm_model.analysis.discover.rules import AMBIGUOUS_Z, EXPLAINED_FLOOR_FRACTION, \
    EXPLAINED_M, mse3


class Verdict(enum.Enum):
    """Whether the final model leaves only measurement noise."""

    EXPLAINED = 'explained'
    NOT_EXPLAINED = 'not_explained'
    FLOOR_UNKNOWN = 'floor_unknown'     # no replicate samples: nothing can be shown noise


@dataclass(frozen=True)
class Judgement:
    """The verdict with its evidence: excess over the floor and the tests still firing."""

    verdict: Verdict
    reason: str
    where: tuple                 # 'level' and the structure tests that fire
    excess_m: float = None
    excess_limit_m: float = None
    stand_in: dict = None        # the misattribution guard, when it applies
    indistinguishable: dict = None  # claimable models the held-out data cannot tell apart

    @property
    def explained(self):
        """Return True for ``Verdict.EXPLAINED``."""
        return self.verdict is Verdict.EXPLAINED


def orientation_measured(phi):
    """Tell whether the tracker reports orientation (not NaN, not one constant value)."""
    finite = phi[np.isfinite(phi)]
    return finite.size > 2 and np.ptp(finite) > 0


def judge(heldout, noise, diagnostics):
    """``EXPLAINED`` only if the held-out residual is noise: level and structure tests."""
    floor = noise['floor_m']
    where = tuple(name for name, d in diagnostics.items() if d.get('structure'))
    if floor is None:
        return Judgement(Verdict.FLOOR_UNKNOWN, 'the noise floor is unknown (no replicate '
                         'samples), so no residual can be shown to be noise', where)
    excess = math.sqrt(max(mse3(heldout) - floor ** 2, 0.0))
    limit = max(EXPLAINED_M, EXPLAINED_FLOOR_FRACTION * floor)
    if excess > limit:
        where = ('level',) + where
    if not where:
        return Judgement(Verdict.EXPLAINED,
                         'the held-out residual is consistent with the noise floor', where,
                         excess, limit)
    return Judgement(Verdict.NOT_EXPLAINED, 'structure remains that the catalog does not '
                     'explain: ' + ', '.join(where), where, excess, limit)


def stand_in(judgement, names):
    """Add the misattribution guard: what was added may mimic what the catalog lacks."""
    firing = [name for name in judgement.where if name != 'level']
    note = (f'the selected effects ({", ".join(names)}) may be standing in for structure the '
            'catalog does not explain; structure tests still firing: '
            f'{", ".join(firing) or "none (only the level is above the floor)"}')
    return dataclasses_replace(judgement, stand_in={
        'effects': list(names), 'structure_tests_firing': firing, 'note': note})


def indistinguishable(judgement, names, alike):
    """
    Name the claimable models the held-out data cannot tell from the selected one.

    ``alike``: the selected entry's ``ambiguous_with``; those not significantly worse
    (paired z < ``AMBIGUOUS_Z``), and a lag and a delay fitted to the same time
    (``evidence.delay_equivalent``), are named (misattribution guard).
    """
    others = []
    for a in alike:
        if a['paired_z'] < AMBIGUOUS_Z or a.get('delay_equivalent'):
            others.append({'effects': list(a['model']), 'paired_z': float(a['paired_z']),
                           'worse_rms_m': float(a['worse_rms_m'])})
            if a.get('delay_equivalent'):
                others[-1]['delay_equivalent'] = True
    if not others:
        return judgement
    shown = '; '.join(f'{"+".join(o["effects"])} (' + (
        'a lag and a delay of the same time agree to first order; the paired z '
        f'{o["paired_z"]:.2f} credits the lag with smoothing the tension noise'
        if o.get('delay_equivalent') else f'paired z = {o["paired_z"]:.2f}') + ')'
        for o in others)
    note = (f'the held-out data do not tell the selected {"+".join(names)} from {shown}: '
            'either may be the cause (their fits are in candidates); a recording that '
            'separates them is needed to decide')
    return dataclasses_replace(judgement, indistinguishable={
        'selected': list(names), 'alternatives': others, 'note': note})
