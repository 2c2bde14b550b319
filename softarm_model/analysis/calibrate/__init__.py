"""
Stiffness-law calibration from static holds, eq. (33)-(36): arrays in, results out.

The paper's method (the default, ``method='two-stage'``): every hold is one trial; per trial,
P = [AE, EI] minimises the tip error (eq. 33-34) with tension-independent laws; then EI(T) is
a weighted least-squares polynomial over the trials (eq. 35, linear) and so is AE(T)
(eq. 36, fifth order). ``method='joint'`` instead fits the law coefficients directly to all
holds at once. MODEL.md: EI is attached to the bending drive |T1 - T2| and AE to the axial
drive T1 + T2 (the arm's tensions, after the tension bias). Held-out errors come from
leaving one trial out.
"""
from softarm_model.analysis.calibrate.common import CalibrationError, law_degree, LAW_FORMS, \
    METHODS, Z95
from softarm_model.analysis.calibrate.heldout import error_stats, sample_errors
from softarm_model.analysis.calibrate.laws import count_levels, fit_joint, fit_law, \
    fit_two_stage, LawFit
from softarm_model.analysis.calibrate.pipeline import calibrate, Calibration
from softarm_model.analysis.calibrate.trial_fit import fit_trial, TrialFit
from softarm_model.analysis.calibrate.trials import Trial, trials_from_recordings

__all__ = ('calibrate', 'Calibration', 'CalibrationError', 'count_levels', 'error_stats',
           'fit_joint', 'fit_law', 'fit_trial', 'fit_two_stage', 'LAW_FORMS', 'law_degree',
           'LawFit', 'METHODS', 'sample_errors', 'Trial', 'TrialFit', 'trials_from_recordings',
           'Z95')
