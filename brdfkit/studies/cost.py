"""What a rendering costs: time to a noise target, and the bias floor beside it.

**Seconds per sample.**  A render of a few milliseconds is timing noise (a 64^2 x 64
spp render takes 6-9 ms), so :func:`seconds_per_spp` times renders that take at
least ``MIN_SECONDS`` (0.25 s) each: a warm-up render (which compiles the kernels
and gives a first estimate) picks the spp, then ``repeats`` renders are timed
(Mitsuba's render time, kernel compilation excluded) and the median seconds per
spp is reported with its spread (half the range, or the scatter pooled over every
render timed with it where that is larger: :func:`pool_spreads`).
:func:`seconds_per_spp_many` times several renders in rounds (the k-th repeat of each,
then the next), so that a change of load on a shared machine does not fall on one of
them alone.  The spp
of a timed render is a power of two (:func:`timing_spp`): it renders in passes of a
power of two, for which Mitsuba compiles one render kernel whatever the power (its
``SamplingIntegrator::render`` shifts the sample index by an opaque log2 of the pass's
spp, and divides by an opaque spp otherwise: two kernels), so that the timed renders
reuse the kernel of the study's other renders instead of compiling one each
(:func:`round_spp` keeps the passes of other renders large: a prime spp would
otherwise be rendered one sample per pass, and time the launches instead of the
samples).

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
>>> round_spp(683, 64), round_spp(300, 64)     # 512 spp per pass at 64 x 64
(768, 300)
>>> timing_spp(700), timing_spp(730), timing_spp(0.3)
(512, 1024, 1)
"""

import math
import statistics

from ..render import MAX_SPP, PASS_SAMPLES, render

MIN_SECONDS = 0.25
#: A timed render aims at this many ``min_seconds`` before its spp is rounded to the
#: nearest power of two (by ratio): it then takes 0.99-1.98 ``min_seconds`` if the
#: estimate holds.
AIM = 1.4
#: The default relMSE noise target of time-to-error figures.
DEFAULT_TARGET = 1e-3


def finite_number(x):
    """Whether ``x`` is a finite int or float (None, NaN, inf and non-numbers are not)."""
    return x is not None and isinstance(x, (int, float)) and math.isfinite(x)


def round_spp(spp, res):
    """``spp`` rounded up so that a render at ``res`` x ``res`` runs in large passes:
    unchanged up to one pass (:data:`~brdfkit.render.PASS_SAMPLES` samples), else a
    multiple of half a pass (at most MAX_SPP)."""
    limit = max(1, PASS_SAMPLES // (res * res))
    spp = max(1, int(spp))
    if spp <= limit:
        return spp
    step = max(1, limit // 2)
    return int(min(MAX_SPP, -(-spp // step) * step))


def timing_spp(spp):
    """The power of two nearest to ``spp`` by ratio, in [1, MAX_SPP]: the spp of a
    timed render (see the module docstring)."""
    return int(min(MAX_SPP, 2 ** max(0, round(math.log2(max(float(spp), 1.0))))))


def timed_renders(scene, material, spp, repeats, res=64, integrator=None, seed=0):
    """``repeats`` renders of ``spp`` each, seeds ``seed``, ``seed + 1``, ...: a list of
    :class:`~brdfkit.render.RenderResult` (their ``seconds`` exclude compilation)."""
    return [render(scene, material, spp=spp, res=res, seed=seed + k, progress=False,
                   integrator=integrator) for k in range(repeats)]


def timing(results):
    """``{"seconds_per_spp", "spread", "spp", "seconds", "repeats"}`` of timed renders
    of equal spp: the median seconds per spp and half the range."""
    spp = results[0].spp
    sps = [r.seconds / spp for r in results]
    return {"seconds_per_spp": statistics.median(sps), "spread": (max(sps) - min(sps)) / 2,
            "spp": spp, "seconds": [r.seconds for r in results], "repeats": len(results)}


def pool_spreads(timings):
    """Raise each timing's ``spread`` (dicts of :func:`timing`; anything else is left
    alone) to at least the relative standard deviation of the repeats, pooled over all
    of them, times its seconds per spp; in place, and returns ``timings``.

    Half the range of two or three repeats is no error bar alone: two renders can take
    the same time by chance (0.18919 s and 0.18915 s in one select run on the standard
    machine, a spread of 1e-4 of the value, where that run's other pairs differed by up
    to 23 %), and the digits printed, the ties in cost and the speed-ups judged
    significant all follow the spread.  The renders timed
    together share the machine and its load, so their scatter is pooled:
    s^2 = sum over timings i and repeats j of (t_ij / mean_i - 1)^2 / sum (n_i - 1).
    Each timing records ``half_range`` (its own spread), ``pooled_relative_sd`` and
    ``pooled_dof``.

    >>> ts = [{"seconds_per_spp": 1.0, "spread": 0.0, "spp": 1, "seconds": [1.0, 1.0]},
    ...       {"seconds_per_spp": 2.0, "spread": 0.2, "spp": 1, "seconds": [1.8, 2.2]}]
    >>> [round(t["spread"], 6) for t in pool_spreads(ts)]     # s = 0.1 over 2 dof
    [0.1, 0.2]
    """
    ss, dof = 0.0, 0
    own = [t for t in timings if isinstance(t, dict)]
    for t in own:
        sps = [x / t["spp"] for x in t["seconds"]]
        mean = statistics.fmean(sps) if sps else 0.0
        if len(sps) > 1 and mean > 0 and all(math.isfinite(x) for x in sps):
            ss += sum((x / mean - 1) ** 2 for x in sps)
            dof += len(sps) - 1
    rel = math.sqrt(ss / dof) if dof else None
    for t in own:
        t.setdefault("half_range", t["spread"])
        t.update(pooled_relative_sd=rel, pooled_dof=dof)
        if rel is not None:
            t["spread"] = max(t["half_range"], rel * t["seconds_per_spp"])
    return timings


def seconds_per_spp(scene, material, res=64, integrator=None, min_seconds=MIN_SECONDS,
                    repeats=3, seed=0, start_spp=8, estimate=None):
    """Median render seconds per spp of ``material`` in ``scene`` at ``res``, from
    ``repeats`` renders of at least ``min_seconds`` each (see the module docstring).
    ``estimate`` (seconds per spp, e.g. another strategy's) replaces the warm-up
    render's estimate; a first try that falls short of ``min_seconds`` is repeated
    at more spp.

    Returns ``{"seconds_per_spp", "spread", "spp", "seconds": [...], "repeats"}`` and
    the fields of :func:`pool_spreads`; ``spread`` is the larger of half the range of
    the repeats' seconds per spp and their standard deviation."""
    out = seconds_per_spp_many([{"scene": scene, "material": material, "res": res,
                                 "integrator": integrator, "seed": seed,
                                 "estimate": estimate}], min_seconds, repeats, start_spp)[0]
    if isinstance(out, BaseException):
        raise out
    return out


def seconds_per_spp_many(jobs, min_seconds=MIN_SECONDS, repeats=3, start_spp=8, pool=True):
    """:func:`seconds_per_spp` of several renders (``jobs``: dicts of ``scene``,
    ``material``, ``res``, ``integrator``, ``seed`` and optionally ``estimate``, seconds
    per spp from some earlier render), interleaved: round k renders the k-th repeat of
    every job, so that a change of the machine's load during the measurement falls on
    every job alike instead of on one.

    A job without an estimate gets one from a warm-up render of ``start_spp``.  In the
    first round each job's spp aims at :data:`AIM` x ``min_seconds`` from its estimate
    times the median ratio measured / estimated of the jobs timed before it (short
    renders overstate the cost per spp), rounded to a power of two (:func:`timing_spp`);
    a first render that falls short of ``min_seconds`` is not kept and sets the spp
    again, at least doubled (at most 4 tries).  A job whose median then still falls
    short is measured again, round and all, at more spp (at most 4 rounds).
    Returns one timing dict (:func:`timing`) per job, or the exception its renders
    raised; with ``pool``, their spreads pooled (:func:`pool_spreads`; a caller that
    times more renders elsewhere pools them all itself)."""
    out = [None] * len(jobs)
    per = {}
    for i, j in enumerate(jobs):
        est = j.get("estimate")
        if est is None or not est > 0:
            try:
                first = _render(j, start_spp, j["seed"])
            except Exception as exc:
                out[i] = exc
                continue
            est = max(first.seconds, 1e-6) / start_spp
        per[i] = est

    def spp_for(per_spp, short_of=0):
        """The spp aiming at AIM x min_seconds; above ``short_of`` (the spp of a render
        that fell short), at least twice that."""
        aim = timing_spp(max(start_spp, AIM * min_seconds / max(per_spp, 1e-9)))
        return min(MAX_SPP, max(aim, 2 * short_of))

    todo, ratios, short = list(per), [], {}
    for _ in range(4):                  # until the median takes min_seconds (or MAX_SPP)
        spp = {i: spp_for(per[i] * (statistics.median(ratios) if ratios else 1.0),
                          short.get(i, 0)) for i in todo}
        runs = {i: [] for i in todo}
        for k in range(repeats):
            for i in todo:
                if out[i] is not None:
                    continue
                try:
                    for attempt in range(4 if k == 0 else 1):
                        r = _render(jobs[i], spp[i], jobs[i]["seed"] + 1 + k + 7 * attempt)
                        if k > 0 or r.seconds >= min_seconds or spp[i] >= MAX_SPP or \
                                attempt == 3:
                            break
                        spp[i] = spp_for(max(r.seconds, 1e-7) / spp[i], spp[i])
                    if k == 0:
                        ratios.append(r.seconds / spp[i] / per[i])
                    runs[i].append(r)
                except Exception as exc:
                    out[i] = exc
        again = []
        for i in todo:
            if out[i] is not None:
                continue
            median = statistics.median(r.seconds for r in runs[i])
            if median >= min_seconds or spp[i] >= MAX_SPP:
                out[i] = timing(runs[i])
            else:
                per[i], short[i] = max(median, 1e-6) / spp[i], spp[i]
                again.append(i)
        todo, ratios = again, []
        if not todo:
            break
    for i in todo:
        out[i] = timing(runs[i])
    return pool_spreads(out) if pool else out


def _render(job, spp, seed):
    return render(job["scene"], job["material"], spp=spp, res=job["res"], seed=seed,
                  progress=False, integrator=job.get("integrator"))


def noise_constant(spp, relmse):
    """c in relMSE = c / spp: the geometric mean of relMSE x spp over the finite,
    positive points (NaN if there are none)."""
    logs = [math.log(e * s) for s, e in zip(spp, relmse)
            if e is not None and s and math.isfinite(e) and e > 0 and s > 0]
    return math.exp(sum(logs) / len(logs)) if logs else float("nan")


def noise_constant_error(spp, relmse):
    """The relative standard error of :func:`noise_constant`: the standard deviation
    of log(relMSE x spp) over the points / sqrt(points) (NaN with fewer than two)."""
    logs = [math.log(e * s) for s, e in zip(spp, relmse)
            if e is not None and s and math.isfinite(e) and e > 0 and s > 0]
    return statistics.stdev(logs) / math.sqrt(len(logs)) if len(logs) > 1 else float("nan")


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
