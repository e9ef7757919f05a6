"""Every QC limit by one name: the single list the command line and the job file take.

The limits are the fields of four threshold classes (:mod:`.thresholds`):
``calibration`` (:class:`~usblcal.verify.thresholds.CalibrationThresholds`), ``verify``
(:class:`~usblcal.verify.checks.VerifyThresholds`), ``sanity``
(:class:`~usblcal.verify.sanity.SanityThresholds`) and ``fixes_form``
(:class:`~usblcal.verify.fixes_form.FormThresholds`). A limit's name is its field's name,
unique across the four: ``usblcal calibrate --limit residual_sd_m=0.8``, a job file's
``[limits]`` table, ``usblcal limits`` (which prints :func:`limits`). Each :class:`Limit`
carries its default, unit, allowed range, one line of meaning and its default's source.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Iterable
from typing import Any

from .._check import Range
from .checks import VerifyThresholds
from .fixes_form import FormThresholds
from .sanity import SanityThresholds
from .thresholds import CalibrationThresholds, helps, ranges, sources

__all__ = ["GROUPS", "GROUP_TITLES", "CHOICES", "Limit", "limits", "limit", "close_names", "parse_limit"]

#: Each group of limits -> its threshold class, in the order ``usblcal limits`` lists them.
GROUPS: dict[str, type] = {"calibration": CalibrationThresholds, "verify": VerifyThresholds,
                           "sanity": SanityThresholds, "fixes_form": FormThresholds}

#: Each group of limits -> what its limits are for, in words.
GROUP_TITLES: dict[str, str] = {"calibration": "calibration QC", "verify": "spin and transit checks",
                                "sanity": "sanity checks of the inputs and the result",
                                "fixes_form": "the check of the fixes' form"}

#: The limits that are a choice, not a number -> the values they take.
CHOICES: dict[str, tuple[str, ...]] = {"reference": ("mean", "known")}


@dataclasses.dataclass(frozen=True)
class Limit:
    """One QC limit: ``name`` (its field's), ``group`` (a key of :data:`GROUPS`), its
    ``default``, ``unit`` ("" for a factor or a count), ``meaning`` (one line), ``source``
    (where the default comes from), ``range`` (numeric limits) or ``choices``."""

    name: str
    group: str
    default: Any
    unit: str
    meaning: str
    source: str
    range: Range | None = None
    choices: tuple[str, ...] | None = None

    def parse(self, text: Any):
        """The value of ``text`` (a string, or a number from a TOML file) for this limit;
        ValueError saying what is wrong (not a number, out of range, not a choice)."""
        if self.choices is not None:
            choice = str(text).strip()
            if choice not in self.choices:
                raise ValueError(f"{self.name} is one of {', '.join(self.choices)}, got {text!r}")
            return choice
        rng = self.range or Range()
        if isinstance(text, bool):
            raise ValueError(f"{self.name} takes a number, got {text!r}")
        try:
            value = (int if rng.integer else float)(str(text).strip()) if isinstance(text, str) else text
        except ValueError:
            raise ValueError(f"{self.name} takes {'a whole number' if rng.integer else 'a number'}, "
                             f"got {text!r}") from None
        why = rng.problem(value)
        if why is not None:
            raise ValueError(f"{self.name} {why}, got {text!r}")
        return int(value) if rng.integer else float(value)

    def to_dict(self) -> dict:
        """The limit as plain values (``usblcal limits --json``)."""
        return {"name": self.name, "group": self.group, "default": self.default, "unit": self.unit,
                "meaning": self.meaning, "source": self.source,
                "range": None if self.range is None else self.range.describe(),
                **({"choices": list(self.choices)} if self.choices is not None else {})}


def _of(group: str, cls: type) -> list[Limit]:
    rng, hlp, src = ranges(cls), helps(cls), sources(cls)
    out = []
    for f in dataclasses.fields(cls):
        if f.name not in hlp:
            continue
        r = rng.get(f.name)
        out.append(Limit(f.name, group, f.default, r.unit if r is not None else "", hlp[f.name], src[f.name], r,
                         CHOICES.get(f.name)))
    return out


def limits(groups: Iterable[str] | None = None) -> list[Limit]:
    """Every limit of ``groups`` (keys of :data:`GROUPS`; None: all), group by group."""
    chosen = list(GROUPS) if groups is None else list(groups)
    unknown = [g for g in chosen if g not in GROUPS]
    if unknown:
        raise ValueError(f"unknown group(s) of limits {', '.join(unknown)}; known: {', '.join(GROUPS)}")
    return [lim for g in chosen for lim in _of(g, GROUPS[g])]


def close_names(name: str, names: Iterable[str] | None = None) -> list[str]:
    """The limit names closest to ``name`` (a misspelling), best first; ``names``: the
    names to choose from (default: every limit's)."""
    pool = [lim.name for lim in limits()] if names is None else list(names)
    near = difflib.get_close_matches(name, pool, n=3, cutoff=0.6)
    return near or [n for n in pool if name and (name in n or n in name)][:3]


def limit(name: str, groups: Iterable[str] | None = None) -> Limit:
    """The limit called ``name`` among ``groups`` (None: all); ValueError naming the close
    names when there is none."""
    pool = limits(groups)
    for lim in pool:
        if lim.name == name:
            return lim
    if groups is not None and any(lim.name == name for lim in limits()):
        raise ValueError(f"{name} is not a limit here (this command's limits: {', '.join(x.name for x in pool)})")
    near = close_names(name, [lim.name for lim in pool])
    raise ValueError(f"unknown limit {name!r}" + (f" (did you mean {' or '.join(near)}?)" if near else "")
                     + "; 'usblcal limits' lists them")


def parse_limit(text: str, groups: Iterable[str] | None = None) -> tuple[str, Any]:
    """``NAME=VALUE`` as (name, value), the value checked by its :class:`Limit`;
    ValueError saying what is wrong."""
    from .._check import name_value_pairs
    ((name, value),) = name_value_pairs("", str(text), example="residual_sd_m=0.8", single=True)
    return name, limit(name, groups).parse(value)
