"""The report under every measure (experiments.measures), rendered to Markdown lines.

Voxels observed, full voxels and voxels above the terrain, each per metre driven, at a spent
battery and per metre of battery: Fig. 4 under each, the verdict of every claim about voxels
per metre (claims 1 and 2, coordinated_plus's gain, the alpha tuning) under each, with the
previous verdict (voxels observed per metre driven, the paper's measure) first, and
coordinated_plus's margin over coordinated in each with its intervals. The verdicts are
claims.py's and further_claims.py's; nothing here decides one.
"""

import math

from viscover_ros.experiments import claims as C
from viscover_ros.experiments import further_claims as F
from viscover_ros.experiments import results as R
from viscover_ros.experiments.measures import AT_BATTERY, MEASURES, PAPER
from viscover_ros.experiments.report_sections import fmt, pct
from viscover_ros.experiments.summary import metric_table

PREVIOUS = " (the paper's; the verdict before issue 20)"  # what the first measure's column is


def measure_name(measure, previous=True):
    """Return a measure's name for a table, the paper's flagged as the previous verdict's."""
    return measure.what + (PREVIOUS if previous and measure is PAPER else '')


def evaluate(plan, rows, strategy='coordinated_plus', baseline='coordinated'):
    """Return {'best', 'falls', 'gain'}: claims 1 and 2 and the gain of ``strategy`` over
    ``baseline``, each a list of verdict objects in the order of MEASURES."""
    return {'best': [C.coordinated_best(plan, rows, m.key) for m in MEASURES],
            'falls': [C.falls_with_robots(plan, rows, m.key) for m in MEASURES],
            'gain': gains(plan, rows, strategy, baseline)}


def gains(plan, rows, strategy, baseline='coordinated'):
    """Return the gain of ``strategy`` over ``baseline`` (further_claims.Gain) under each of
    MEASURES."""
    return [F.gain(plan, rows, strategy, baseline, m.key) for m in MEASURES]


def battery_note(rows):
    """Return the sentence that says whether the counts are at a spent battery."""
    ok = [r for r in rows if r['status'] == R.STATUS_OK]
    robots = sum(r['robots'] for r in ok)
    spent = sum(r['robots_battery'] or 0 for r in ok)
    left = [r['battery_left_m'] / r['robots'] for r in ok if r['battery_left_m'] is not None]
    return (f'At a spent battery: {spent} of the {robots} robots of the finished runs stopped '
            f"because their battery could not pay for a move (the paper's stopping rule; the "
            f'others found no candidate left or reached max_steps), with '
            f'{fmt(sum(left) / len(left) if left else math.nan)} m of battery left per robot '
            f'on average. Every strategy has the same battery, so these counts compare the '
            f'strategies; a larger team has a larger battery, so they do not compare teams.')


def fig4_lines(plan, rows, summary):
    """Return Fig. 4 under every measure but the paper's (which the report gives first):
    mean ± standard error over the seeds, one table per measure."""
    lines = [battery_note(rows), '']
    for m in MEASURES:
        if m is PAPER:
            continue
        lines += [f'{m.what[0].upper() + m.what[1:]}:', '']
        lines += metric_table(plan, summary, m.key, m.digits) + ['']
    return lines


def _range(xs):
    """Return the range of relative differences as text ('+1.2 to +5.0 %'), or n/a."""
    xs = sorted(x for x in xs if x is not None and math.isfinite(x))
    if not xs:
        return 'n/a'
    return f'{pct(xs[0])} %' if xs[0] == xs[-1] else f'{pct(xs[0])} to {pct(xs[-1])} %'


def best_lines(verdicts):
    """Return claim 1's table under every measure (claims.CoordinatedBest, one per measure)."""
    first = next((v for v in verdicts if not v.untested), None)
    if first is None:
        return []
    others = first.others
    lines = ['Under every measure (relative difference: coordinated against the other, range '
             'over the cells with 2 or more robots):', '',
             '| measure | verdict | significantly better | scenes where it is at every team '
             'size | ' + ' | '.join(f'vs {o}' for o in others) + ' |',
             '|---|---|---|---|' + '---|' * len(others)]
    for m, v in zip(MEASURES, verdicts):
        ranges = [_range(x.test.relative for cell in v.cells for x in cell.versus
                         if x.other == o and not x.same_algorithm) for o in others]
        lines.append(f'| {measure_name(m)} | **{v.verdict}** | {v.n_ok} of {v.n_all} | '
                     f'{", ".join(v.good_scenes) or "none"} | ' + ' | '.join(ranges) + ' |')
    return lines + ['']


def falls_lines(verdicts):
    """Return claim 2's table under every measure (claims.FallsWithRobots, one per measure)."""
    lines = ['Under every measure:', '',
             '| measure | verdict | series that fall at every added robot | slopes per robot '
             'significantly below 0 |', '|---|---|---|---|']
    for m, v in zip(MEASURES, verdicts):
        if v.untested:
            why = 'a count' if v.untested == C.NOT_A_RATE else v.untested
            lines.append(f'| {measure_name(m)} | {v.verdict} ({why}) | – | – |')
            continue
        below = sum(1 for s in v.series if s.slope < 0 and s.p < C.SIGNIFICANCE)
        lines.append(f'| {measure_name(m)} | **{v.verdict}** | {v.n_ok} of {v.n_all} | '
                     f'{below} of {len(v.series)} |')
    if any(v.untested == C.NOT_A_RATE for v in verdicts):
        lines += ['', f'Counts {AT_BATTERY} are not tested: {C.NOT_A_RATE}.']
    return lines + ['']


def _estimate(e):
    return f'{pct(e[0])} % [{pct(e[1])}, {pct(e[2])}]'


def gain_lines(verdicts):
    """Return the gain's tables under every measure (further_claims.Gain, one per measure):
    the margin with its bootstrap intervals, and each cell's relative difference with its
    Welch interval."""
    first = next((v for v in verdicts if not v.untested), None)
    if first is None:
        return []
    s, b = first.strategy, first.baseline
    lines = [f"{s}'s margin over {b} under every measure: the mean relative difference over "
             'the cells (bootstrap 95 % interval), and the cells whose Welch 95 % interval of '
             'the difference lies above or below 0:', '',
             '| measure | verdict | 2 or more robots | 1 robot | cells above 0 | cells below 0 |',
             '|---|---|---|---|---|---|']
    for m, v in zip(MEASURES, verdicts):
        est = v.estimates
        lines.append(f'| {measure_name(m)} | **{v.verdict}** | {_estimate(est["multi"])} | '
                     + (_estimate(est['single']) if v.has_single else '–')
                     + f' | {v.positive} of {len(v.cells)} | {v.negative} of {len(v.cells)} |')
    lines += ['', f'Each cell: {s} against {b}, relative difference in % [Welch 95 % '
              'interval]:', '',
              '| scene | robots | ' + ' | '.join(m.what for m in MEASURES) + ' |',
              '|---|---|' + '---|' * len(MEASURES)]
    for k, cell in enumerate(first.cells):
        tests = [v.cells[k].test for v in verdicts]
        lines.append(f'| {cell.scene} | {cell.robots} | ' + ' | '.join(
            f'{pct(c.relative)} [{pct(c.relative_lo)}, {pct(c.relative_hi)}]' for c in tests)
            + ' |')
    return lines + ['']


def alpha_verdict(metric):
    """Return the alpha claim's verdict under one measure (further_claims.AlphaMetric): holds
    when 15 is the best alpha on average."""
    return C.HOLDS if metric.best == 15.0 else f'{C.FAILS} (best {metric.best:g})'


def verdict_lines(measured, alpha=None):
    """Return the table of every verdict about voxels per metre under every measure (a row
    each, the paper's first); measured: ``evaluate``'s; alpha: further_claims.Alpha or None."""
    gain = measured['gain'][0]
    claims = ['coordinated beats uncoordinated and random on every scene',
              'it falls as robots are added', f'{gain.strategy} gains over {gain.baseline}']
    by = {}
    if alpha is not None and not alpha.untested:
        claims.append('the best alpha is 15')
        by = {m.metric: m for m in alpha.metrics}
    lines = ['| measure | ' + ' | '.join(claims) + ' |', '|---|' + '---|' * len(claims)]
    for k, m in enumerate(MEASURES):
        cells = [f'**{measured[c][k].verdict}**' for c in ('best', 'falls', 'gain')]
        if len(claims) > 3:
            cells.append(f'**{alpha_verdict(by[m.key])}**' if m.key in by else 'n/a')
        lines.append(f'| {measure_name(m)} | ' + ' | '.join(cells) + ' |')
    return lines
