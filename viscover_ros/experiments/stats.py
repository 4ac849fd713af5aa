"""The statistics of the reports: mean and standard error, Welch and paired t tests, intervals.

Standard error = std(ddof=1) / sqrt(n). The mean and the standard error are sums taken with
math.fsum, which rounds once, at the end: so they do not depend on the order of the values
(a running sum does, in the last digit), and a sweep resumed after a kill, whose runs.csv
holds its rows in another order, summarises byte for byte as an uninterrupted one.

Welch's t test (unequal variances) compares two strategies over their repetitions; its interval
is the Welch-Satterthwaite t interval of the difference of means. Two groups without any spread
are decided exactly (p = 1 when equal, 0 when not), where the t statistic would be undefined.
"""

from dataclasses import dataclass
import math
import warnings

import numpy as np
from scipy import stats

CONFIDENCE = 0.95


def mean_se(values):
    """Return (n, mean, standard error) of finite values (NaN where undefined), the same
    whatever their order (math.fsum)."""
    x = [float(v) for v in values if v is not None and math.isfinite(v)]
    n = len(x)
    if n == 0:
        return 0, math.nan, math.nan
    mean = math.fsum(x) / n
    if n == 1:
        return n, mean, math.nan
    var = math.fsum((v - mean) ** 2 for v in x) / (n - 1)
    return n, mean, math.sqrt(var) / math.sqrt(n)


@dataclass(frozen=True)
class Comparison:
    """a vs b: means, difference (a - b) with its interval, t, df and the two-sided p."""

    n_a: int
    n_b: int
    mean_a: float
    mean_b: float
    diff: float
    lo: float
    hi: float
    t: float
    df: float
    p: float

    @property
    def relative(self):
        """Return the difference relative to b's mean (NaN when b's mean is 0)."""
        return self.diff / self.mean_b if self.mean_b else math.nan

    @property
    def relative_lo(self):
        return self.lo / self.mean_b if self.mean_b else math.nan

    @property
    def relative_hi(self):
        return self.hi / self.mean_b if self.mean_b else math.nan


def _clean(values):
    return np.asarray([v for v in values if v is not None and math.isfinite(v)],
                      dtype=np.float64)


def _degenerate(a, b):
    """Return a Comparison when neither sample has spread (t undefined), else None."""
    if len(a) and len(b) and np.ptp(a) == 0 and np.ptp(b) == 0:
        d = float(a.mean() - b.mean())
        return Comparison(len(a), len(b), float(a.mean()), float(b.mean()), d, d, d,
                          0.0 if d == 0 else math.copysign(math.inf, d), math.nan,
                          1.0 if d == 0 else 0.0)
    return None


def welch(a, b, confidence=CONFIDENCE):
    """Return the Welch comparison of samples a and b (sequences of numbers)."""
    a, b = _clean(a), _clean(b)
    if len(a) < 2 or len(b) < 2:
        nan = math.nan
        return Comparison(len(a), len(b), float(a.mean()) if len(a) else nan,
                          float(b.mean()) if len(b) else nan,
                          float(a.mean() - b.mean()) if len(a) and len(b) else nan,
                          nan, nan, nan, nan, nan)
    exact = _degenerate(a, b)
    if exact is not None:
        return exact
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        res = stats.ttest_ind(a, b, equal_var=False)
        ci = res.confidence_interval(confidence)
    return Comparison(len(a), len(b), float(a.mean()), float(b.mean()),
                      float(a.mean() - b.mean()), float(ci.low), float(ci.high),
                      float(res.statistic), float(res.df), float(res.pvalue))


def paired(a, b, confidence=CONFIDENCE):
    """Return the paired comparison of {seed: value} maps a and b over their common seeds."""
    seeds = sorted(set(a) & set(b))
    x = np.asarray([a[s] for s in seeds], dtype=np.float64)
    y = np.asarray([b[s] for s in seeds], dtype=np.float64)
    nan = math.nan
    if len(seeds) < 2:
        return Comparison(len(x), len(y), nan, nan, nan, nan, nan, nan, nan, nan)
    d = x - y
    if np.ptp(d) == 0:
        dd = float(d[0])
        return Comparison(len(x), len(y), float(x.mean()), float(y.mean()), dd, dd, dd,
                          0.0 if dd == 0 else math.copysign(math.inf, dd), nan,
                          1.0 if dd == 0 else 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        res = stats.ttest_rel(x, y)
        ci = res.confidence_interval(confidence)
    return Comparison(len(x), len(y), float(x.mean()), float(y.mean()), float(d.mean()),
                      float(ci.low), float(ci.high), float(res.statistic), float(res.df),
                      float(res.pvalue))


def bootstrap_ratio(groups, rng, n_boot=10000, confidence=CONFIDENCE):
    """Return (estimate, lo, hi) of the mean over groups of mean(a) / mean(b) - 1.

    groups: list of (a, b) samples (e.g. one per scene and team size); each bootstrap replicate
    resamples a and b within every group with replacement (percentile interval). rng: a
    numpy Generator (seeded by the caller, so the interval is reproducible).
    """
    pairs = [(_clean(a), _clean(b)) for a, b in groups]
    pairs = [(a, b) for a, b in pairs if len(a) and len(b) and b.mean() != 0]
    if not pairs:
        return math.nan, math.nan, math.nan
    est = float(np.mean([a.mean() / b.mean() - 1.0 for a, b in pairs]))
    reps = np.zeros(n_boot)
    for a, b in pairs:
        ia = rng.integers(len(a), size=(n_boot, len(a)))
        ib = rng.integers(len(b), size=(n_boot, len(b)))
        reps += a[ia].mean(axis=1) / b[ib].mean(axis=1) - 1.0
    reps /= len(pairs)
    tail = (1.0 - confidence) / 2.0
    return est, float(np.quantile(reps, tail)), float(np.quantile(reps, 1.0 - tail))


def bootstrap_argmax(groups, rng, n_boot=10000, confidence=CONFIDENCE):
    """Return (best, lo, hi, share): which of K options has the highest mean over groups of
    mean(option) / max over the options of mean(option), with a bootstrap interval.

    groups: list of K-lists of samples (one K-list per group, e.g. the alphas of one scene and
    team size); a group whose means are all missing or whose best is not positive is left out,
    an option without values in a group is left out of that group. best: the index of the
    highest average; lo, hi: the percentile interval of the bootstrap replicates' argmax, as
    indices (the options in their order, e.g. the alphas ascending); share: the replicates
    whose argmax is ``best``. Each replicate resamples every sample with replacement. rng: a
    numpy Generator (seeded by the caller). (-1, -1, -1, nan) when no group counts.
    """
    samples = [[_clean(x) for x in g] for g in groups]
    k = max((len(g) for g in samples), default=0)
    points, reps = [], []
    for g in samples:
        means = np.array([x.mean() if len(x) else np.nan for x in g] + [np.nan] * (k - len(g)))
        if not np.isfinite(means).any() or np.nanmax(means) <= 0:
            continue
        points.append(means / np.nanmax(means))
        rep = np.full((n_boot, k), np.nan)
        for j, x in enumerate(g):
            if len(x):
                rep[:, j] = x[rng.integers(len(x), size=(n_boot, len(x)))].mean(axis=1)
        top = np.nanmax(rep, axis=1, keepdims=True)
        with np.errstate(divide='ignore', invalid='ignore'):
            reps.append(np.where(top > 0, rep / top, np.nan))
    if not points:
        return -1, -1, -1, math.nan
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)  # an option missing in every group
        point = np.nanmean(np.array(points), axis=0)
        avg = np.nanmean(np.array(reps), axis=0)  # (n_boot, k)
    best = int(np.nanargmax(point))
    finite = np.isfinite(avg)
    arg = np.where(finite.any(axis=1), np.where(finite, avg, -np.inf).argmax(axis=1), best)
    tail = (1.0 - confidence) / 2.0
    return (best, int(np.quantile(arg, tail, method='lower')),
            int(np.quantile(arg, 1.0 - tail, method='higher')), float(np.mean(arg == best)))


def fmt_p(p):
    """Return a p-value as text (``< 1e-6`` below that)."""
    if p is None or not math.isfinite(p):
        return 'n/a'
    if p < 1e-6:
        return '< 1e-6'
    return f'{p:.2g}' if p < 0.01 else f'{p:.3f}'
