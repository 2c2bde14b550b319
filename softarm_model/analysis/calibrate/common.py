"""Calibration stage 0: methods, law forms, numeric floors and the error type."""
import math

METHODS = ('two-stage', 'joint')
LAW_FORMS = {'constant': 0, 'linear': 1}
Z95 = 1.959963984540054
MIN_SCATTER_M = 1e-5       # floor on a robust scatter scale, so noiseless data keep samples
ROBUST_MIN = 5             # samples a hold needs before outliers are rejected
SEM_FLOOR_M = 1e-6         # floor on a hold's standard error of the mean tip
LEVEL_GAP_N = 0.1          # drives closer than this are one tension level
LOG_EI_BOUNDS = (math.log(1e-5), math.log(10.0))   # N m^2
LOG_AE_BOUNDS = (math.log(0.1), math.log(1e6))     # N
FAILED_RESIDUAL = 1e3      # whitened residual of a solve that failed (steers the fit away)


class CalibrationError(ValueError):
    """The data cannot support the requested calibration; the message names what is missing."""


def law_degree(form):
    """Return the polynomial degree of a law form: 'constant', 'linear' or an integer."""
    if isinstance(form, str) and form in LAW_FORMS:
        return LAW_FORMS[form]
    try:
        degree = int(form)
    except (TypeError, ValueError):
        raise ValueError(f'law form must be constant, linear or a degree 0-8, got {form!r}')
    if not 0 <= degree <= 8 or str(form).strip() not in (str(degree), f'{degree}.0'):
        raise ValueError(f'law degree must be an integer in 0-8, got {form!r}')
    return degree
