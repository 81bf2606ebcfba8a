"""The record every check returns, and the statistics they share."""

from dataclasses import dataclass, field
from statistics import NormalDist


@dataclass
class CheckResult:
    """Outcome of one check of one BSDF.

    Attributes
    ----------
    name : str
        ``"energy"``, ``"reciprocity"``, ``"sampling"`` or ``"finite"``.
    passed : bool
    summary : str
        The key figure, for one table cell.
    threshold : dict
        The thresholds used, each with the reason it has that value.
    figures : dict
        Everything measured, JSON-serialisable.
    """

    name: str
    passed: bool
    summary: str
    threshold: dict = field(default_factory=dict)
    figures: dict = field(default_factory=dict)

    def __repr__(self):
        return f"CheckResult({self.name!r}, passed={self.passed}, summary={self.summary!r})"

    def to_dict(self):
        return {"passed": bool(self.passed), "summary": self.summary,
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
