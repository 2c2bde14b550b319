"""Discovery stage 0: the claim and verdict rules, and the residual scores they use."""
import math

import numpy as np

# Claim rule (see the module docstring and docs/discover.md for how these were chosen).
CLAIM_M = 0.25e-3               # systematic RMS a claimed effect must remove [m]
CLAIM_FLOOR_FRACTION = 0.25     # ... or this fraction of the noise floor, if larger
CLAIM_EXCESS_FRACTION = 0.10    # ... and this share of the reference's excess MSE
CLAIM_FOLD_FRACTION = 0.75      # share of held-out folds that must improve
CLAIM_Z = 1.5                   # paired per-hold z: the gain is not one hold's
AMBIGUOUS_Z = 2.0               # the best is not significantly better than the runner-up
DELAY_EQUIVALENT_FRACTION = 0.25  # a lag tau and a delay within this share: alike (evidence)
UNIDENTIFIABLE_M = 2e-5         # predictions move less than this over the bounds [m]
CONFOUNDED_COS = 0.95           # two effects move the predictions (almost) alike
EXPLAINED_M = 0.25e-3           # excess over the floor still called noise [m]
EXPLAINED_FLOOR_FRACTION = 0.3  # ... or this fraction of the floor, if larger
FIT_SAMPLES = 2000              # samples for the coarse fit (decimated evenly)
# A 3-D batch solve costs about 4x a planar one. There the coarse fit uses a quarter of the
# samples and the Gauss-Newton Jacobian is differenced at one sample per residual bin (BIN_S):
# within 0.1 s it does not change beyond the finite-difference error.
FIT_SAMPLES_3D = 500
GRID_STRIDE_3D = 2              # ... the grid of a scalar fit on every other one (Brent on all)
# ... and a candidate whose coarse fit removes less than this share of the RMS a claim
# needs (in sample, which a held-out gain does not exceed) is not fitted on the blocks.
SCREEN_FRACTION = 0.5
GRID_POINTS = 9
STEP_FRACTION = 0.01            # finite-difference step, share of the bounds
JACKKNIFE_GROUPS = 20
BEAM = 3                        # models a stage extends: the best and its near-equals
FAILED_PENALTY_M = 0.15         # residual charged for a sample whose solve fails [m]
DENOISE_STEADY_S = 10.0         # running mean over steady tension stretches [s]
DENOISE_DETECT_S = 0.5          # a stretch is steady when it stays in its noise band this long
DENOISE_RAMP_S = 0.05           # ... and over everything else [s]
BIN_S = 0.1                     # fits use residuals averaged over bins this long [s]
NEAR_BOUND_FRACTION = 0.05      # an estimate this close to a search bound is reported so


def penalised_sse(residual, axes=2):
    """Sum of squared residuals on the fitted axes; failed solves are charged a large one."""
    xy = residual[:, :axes]
    bad = ~np.isfinite(xy).all(axis=1)
    return float(np.sum(xy[~bad] ** 2) + np.count_nonzero(bad) * FAILED_PENALTY_M ** 2)


def mse3(residual):
    """Mean squared 3-D residual over the finite samples."""
    sq = np.sum(residual ** 2, axis=1)
    return float(np.mean(sq[np.isfinite(sq)])) if np.isfinite(sq).any() else math.nan


def rmse(mse):
    """Return the root of ``mse``, None where it is not finite."""
    return math.sqrt(mse) if mse is not None and math.isfinite(mse) else None
