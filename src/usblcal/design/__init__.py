"""Design: survey planning (Cramer-Rao bounds, ``usblcal plan``) and Monte Carlo studies
(``usblcal study``)."""

from .plan import CrbResult, compare_patterns, cramer_rao, parse_pattern, plan_scenario
from .study import VARIATIONS, StudyConfig, StudyResult, run_study, summarize, trial

__all__ = ["CrbResult", "compare_patterns", "cramer_rao", "parse_pattern", "plan_scenario", "VARIATIONS", "StudyConfig",
           "StudyResult", "run_study", "summarize", "trial"]
