"""Simulation matching: the 6-DOF fitted to a fused track (Jaffe 1971, Figs. 5-8 as fits).

Stages, each a function of the previous one's table:

- `synthetic.synthetic_track`: a fused track from the simulator plus measured-size noise;
- `fit.fit_drop`: one drop's C_dyn, C_mα, C_Lα (under a prior) and release conditions, with a
  covariance scaled for correlated residuals, identifiability notes and `to_json()` (fit.json);
- `profile.profile_cdyn`: the profile likelihood of C_dyn;
- `campaign.fit_campaign`: shared coefficients from several drops of one model;
- `bracket.bracket_curves`: the paper's view, α_t curves for a bracket of C_dyn values.
"""

from annulus.match.bracket import PAPER_BRACKET, bracket_curves
from annulus.match.campaign import CampaignResult, fit_campaign
from annulus.match.fit import CLALPHA_PRIOR_SIGMA, Estimate, FitResult, fit_drop
from annulus.match.forward import DropData
from annulus.match.profile import Profile, profile_cdyn
from annulus.match.synthetic import synthetic_track

__all__ = ["CLALPHA_PRIOR_SIGMA", "PAPER_BRACKET", "CampaignResult", "DropData", "Estimate",
           "FitResult", "Profile", "bracket_curves", "fit_campaign", "fit_drop", "profile_cdyn",
           "synthetic_track"]
