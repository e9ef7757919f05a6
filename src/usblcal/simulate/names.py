"""The names the simulated field surveys take (pure Python: the command line's options read
them without importing numpy's users)."""

__all__ = ["PATTERNS", "FIXES_FORM_NAMES", "NOISE_NAMES", "OLD_NAMES", "TELEGRAM_FAMILIES", "ATTITUDE_TELEGRAMS"]

#: Field patterns (usblcal.simulate.patterns.pattern).
PATTERNS = ("lines", "spin", "cardinal", "box", "star")
#: Output forms of the fixes (usblcal.simulate.system.FIXES_FORMS).
FIXES_FORM_NAMES = ("raw", "levelled", "north-up", "position")
#: Named instrument noise (usblcal.simulate.survey.NOISE_PRESETS).
NOISE_NAMES = ("field", "chen2013", "none")
#: Old names of the Chen 2013 sea trial's scenario, pattern, noise and study variation
#: (``seed``), read as the new one with a deprecation (kept for one release).
OLD_NAMES = {"seed": "chen2013"}
#: Raw-log families (usblcal.simulate.telegrams.FAMILY_STREAMS gives each one's streams).
TELEGRAM_FAMILIES = ("psimssb", "psimssb-north", "psimssb-grid", "ptsax", "ptsag", "psonlld", "usbllong")
#: Heading and attitude telegrams a raw log can carry (each family has its own by default).
ATTITUDE_TELEGRAMS = ("hdt+tss1", "pashr", "hdt+phtro", "prdid", "em3000")
