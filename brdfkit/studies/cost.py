"""What a rendering costs: time to a noise target, and the bias floor beside it.

**Seconds per sample.**  A render of a few milliseconds is timing noise (a 64^2 x 64
spp render takes 6-9 ms), so :func:`seconds_per_spp` times renders that take at
least ``MIN_SECONDS`` (0.25 s) each: a warm-up render (which compiles the kernels
and gives a first estimate) picks the spp, then ``repeats`` renders are timed
(Mitsuba's render time, kernel compilation excluded) and the median seconds per
spp is reported with its spread (half the range).

**Noise.**  An unbiased estimator's relMSE against its own converged image falls as
c / spp.  :func:`noise_constant` is c from measured (spp, relMSE) points, the
geometric mean of relMSE x spp (the least-squares fit of log relMSE = log c - log
spp with the slope held at -1).  The samples to reach a target relMSE are c /
target, and the **time to error** is that times the seconds per spp
(:func:`time_to_error`).

**Bias.**  An approximate model's error against the exact reference stops falling
at its bias floor B (its converged relMSE against the reference, less the
reference's own noise), so its expected error after t seconds is B + k / t with
k = c x seconds per spp (:func:`error_at_time`).  The exact model has B = 0 and
its own k; the approximation is the better buy until the **crossover** t* = (k_exact
- k_approx) / B (:func:`crossover`), after which the exact model is.

>>> c = noise_constant([4, 16, 64], [0.5, 0.125, 0.03125])
>>> round(c, 6)
2.0
>>> time_to_error(c, 1e-3, 2e-3)     # 2000 spp at 2 ms each
4.0
>>> crossover(bias=0.01, k_approx=0.002, k_exact=0.005)   # seconds
0.3
"""

import math
import statistics

from ..render import MAX_SPP, render

MIN_SECONDS = 0.25
#: The default relMSE noise target of time-to-error figures.
DEFAULT_TARGET = 1e-3


def seconds_per_spp(scene, material, res=64, integrator=None, min_seconds=MIN_SECONDS,
                    repeats=3, seed=0, start_spp=8):
    """Median render seconds per spp of ``material`` in ``scene`` at ``res``, from
    ``repeats`` renders of at least ``min_seconds`` each (see the module docstring).

    Returns ``{"seconds_per_spp", "spread", "spp", "seconds": [...], "repeats"}``;
    ``spread`` is half the range of the repeats' seconds per spp."""
    kw = {"res": res, "progress": False, "integrator": integrator}
    first = render(scene, material, spp=start_spp, seed=seed, **kw).seconds
    per = max(first, 1e-6) / start_spp
    spp = start_spp
    for _ in range(4):                  # until a render takes min_seconds (or MAX_SPP)
        spp = int(min(MAX_SPP, max(start_spp, math.ceil(1.2 * min_seconds / per))))
        times = [render(scene, material, spp=spp, seed=seed + 1 + k, **kw).seconds
                 for k in range(repeats)]
        per = statistics.median(times) / spp
        if statistics.median(times) >= min_seconds or spp >= MAX_SPP:
            break
    sps = [t / spp for t in times]
    return {"seconds_per_spp": statistics.median(sps), "spread": (max(sps) - min(sps)) / 2,
            "spp": spp, "seconds": times, "repeats": repeats}


def noise_constant(spp, relmse):
    """c in relMSE = c / spp: the geometric mean of relMSE x spp over the finite,
    positive points (NaN if there are none)."""
    logs = [math.log(e * s) for s, e in zip(spp, relmse)
            if e is not None and s and math.isfinite(e) and e > 0 and s > 0]
    return math.exp(sum(logs) / len(logs)) if logs else float("nan")


def time_to_error(c, target, seconds_per_sample):
    """Seconds to reach relMSE ``target`` for noise constant ``c`` at
    ``seconds_per_sample`` (seconds per spp)."""
    return c / target * seconds_per_sample


def error_at_time(t, bias, k):
    """Expected relMSE after ``t`` seconds: bias floor ``bias`` plus k / t."""
    return bias + k / t


def crossover(bias, k_approx, k_exact):
    """Seconds after which the exact model (no bias, k_exact) has the smaller expected
    error than the approximation (``bias``, k_approx): 0 if the exact one is never
    worse, inf if the approximation has no bias."""
    if k_exact <= k_approx:
        return 0.0
    if not bias > 0:
        return float("inf")
    return (k_exact - k_approx) / bias
