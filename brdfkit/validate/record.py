"""The record every check returns, verdicts from effect sizes, and shared statistics.

A statistical finding has two properties: whether it is *significant* (beyond
what chance and float precision explain, at the check's share of the material's
significance) and how *large* it is (its effect: a relative difference).  A
check's verdict per finding is

* ``fail``: significant and larger than the practical tolerance;
* ``warn``: significant but within the tolerance (real, and too small to matter
  for rendering: Mitsuba's Beckmann G1 approximation, 0.33 %, is one);
* ``pass``: not significant.

The check's verdict is the worst of its findings.  Non-finite values met by a
check's own queries are always ``fail``: no check passes while ignoring them.
"""

from dataclasses import dataclass, field
from statistics import NormalDist

#: Verdicts, best first.  ``skipped``: the law could not be tested (a BSDF made of
#: delta components only has no pdf to test): not a failure, never a pass.
VERDICTS = ("pass", "skipped", "warn", "fail")

#: Practical tolerances (relative effect sizes), per check; see each check.
DEFAULT_TOLERANCES = {"energy": 0.01, "sampling": 0.01, "reciprocity": 0.01}


def judge(significant, effect, tolerance):
    """``"fail"``, ``"warn"`` or ``"pass"`` for one finding.

    >>> judge(True, 0.0033, 0.01), judge(True, 0.5, 0.01), judge(False, 0.5, 0.01)
    ('warn', 'fail', 'pass')
    """
    if not significant:
        return "pass"
    return "fail" if not effect <= tolerance else "warn"


def worst(verdicts):
    """The worst of several verdicts (``pass`` for none).

    >>> worst(["pass", "warn", "pass"])
    'warn'
    """
    return max(verdicts, key=VERDICTS.index, default="pass")


def finding(significant, effect, tolerance, **details):
    """A JSON record of one finding with its verdict (a NaN effect fails)."""
    effect = float(effect)
    return {"significant": bool(significant), "effect": effect,
            "tolerance": float(tolerance), "verdict": judge(significant, effect, tolerance),
            **details}


@dataclass
class CheckResult:
    """Outcome of one check of one BSDF.

    Attributes
    ----------
    name : str
        ``"energy"``, ``"reciprocity"``, ``"sampling"`` or ``"finite"``.
    verdict : str
        ``"pass"``, ``"skipped"`` (not tested), ``"warn"`` or ``"fail"``.
    summary : str
        The key figure, for one table cell.
    threshold : dict
        The thresholds used, each with the reason it has that value.
    figures : dict
        Everything measured, JSON-serialisable; ``figures["effects"]`` holds
        the findings (see :func:`finding`).
    """

    name: str
    verdict: str
    summary: str
    threshold: dict = field(default_factory=dict)
    figures: dict = field(default_factory=dict)

    def __post_init__(self):
        if isinstance(self.verdict, bool):         # a plain pass/fail check
            self.verdict = "pass" if self.verdict else "fail"
        if self.verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {VERDICTS}, got {self.verdict!r}")

    @property
    def passed(self):
        """False only on ``fail`` (a ``warn`` passes)."""
        return self.verdict != "fail"

    def __repr__(self):
        return f"CheckResult({self.name!r}, verdict={self.verdict!r}, summary={self.summary!r})"

    def to_dict(self):
        return {"passed": bool(self.passed), "verdict": self.verdict, "summary": self.summary,
                "threshold": self.threshold, **self.figures}


def sidak(alpha, count):
    """Per-test significance so that ``count`` independent tests have ``alpha`` together.

    >>> round(sidak(0.01, 1), 6)
    0.01
    >>> round(sidak(0.01, 10), 6)
    0.001005
    """
    return 1.0 - (1.0 - alpha) ** (1.0 / max(int(count), 1))


def two_sided_z(alpha):
    """The z with P(|Z| > z) = alpha for a standard normal Z.

    >>> round(two_sided_z(0.05), 3)
    1.96
    """
    return NormalDist().inv_cdf(1.0 - alpha / 2.0)


def one_sided_z(alpha):
    """The z with P(Z > z) = alpha."""
    return NormalDist().inv_cdf(1.0 - alpha)
