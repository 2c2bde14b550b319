"""
Discovery: find where the model is wrong, trace it to a catalog effect, add it, re-score.

Arrays in, a report dict and updated params out (no ROS, no files). Every prediction goes
through ``analysis.recording.predict``, on the recording with its tensions denoised
(``denoised_tensions``: errors in variables). The steps (docs/discover.md):

1. Baseline residual at every tracker stamp; noise floor from static holds
   (``residuals.noise_floor``); structure tests (``residuals.diagnose``).
2. Each effect of ``model.effects.EFFECTS`` is one bounded scalar. It is fitted on the whole
   recording (grid, then bounded Brent on a decimated set, then a Gauss-Newton polish on all
   samples) and, for scoring, refitted without each of K contiguous time blocks (the fold
   fits are Gauss-Newton steps from the full fit) and predicted on the block it did not see.
3. A candidate is claimed only if its held-out improvement is material (it removes at least
   ``CLAIM_M`` of systematic RMS and ``CLAIM_EXCESS_FRACTION`` of the reference's excess over
   the noise floor, credited at most up to that excess), consistent (most folds improve; the
   paired per-hold gain is positive beyond noise) and a BIC with an autocorrelation-corrected
   sample size agrees. A second effect must pass the same test against the model it
   extends; ambiguous near-equals of a stage's best are extended too (a small beam).
4. The selected effects get 95 % intervals from a delete-a-group jackknife over contiguous
   holds and ramps (autocorrelated residuals make a Hessian interval far too narrow).
5. The verdict ``explained`` holds only if the held-out residual of the final model is
   within a material margin of the noise floor and no structure test still fires.
"""
from softarm_model.analysis.discover.pipeline import discover, Discovery
from softarm_model.analysis.discover.report import Scores, SelectedEffect
from softarm_model.analysis.discover.tensions import denoised_tensions
from softarm_model.analysis.discover.verdict import Judgement, Verdict

__all__ = ('denoised_tensions', 'discover', 'Discovery', 'Judgement', 'Scores',
           'SelectedEffect', 'Verdict')
