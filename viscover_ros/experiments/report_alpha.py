"""The alpha sweep's section of the report: whether alpha 15 is the best (the paper's tuning),
each measure's best on average, and each scene's best alpha with its bootstrap interval
(further_claims.alpha rendered)."""

from viscover_ros.experiments import claims as C
from viscover_ros.experiments import further_claims as F
from viscover_ros.experiments.measures import BY_KEY, OBSERVED
from viscover_ros.experiments.report_sections import Claim, fmt
from viscover_ros.experiments.stats import fmt_p


def _alpha_metric_lines(v, m):
    """Return the summary part and the lines of one AlphaMetric ``m`` of the Alpha ``v``."""
    alphas = v.alphas
    edge = ''
    if m.best in (alphas[0], alphas[-1]):
        edge = (f', the {"smallest" if m.best == alphas[0] else "largest"} value tried')
    part = (f'by {m.metric} the best on average is {m.best:g}{edge} (15 reaches '
            f"{100 * m.share15:.1f} % of each cell's best and is within noise of it in "
            f'{m.within15} of {m.cells_tested} cells)')
    table = ['| scene | robots | ' + ' | '.join(f'{a:g}' for a in alphas)
             + ' | best | alpha 15 vs best: p |', '|---|---|' + '---|' * len(alphas) + '---|---|']
    for cell in m.cells:
        table.append(f'| {cell.scene} | {cell.robots} | '
                     + ' | '.join(fmt(x, m.digits) for x in cell.means)
                     + f' | {cell.best:g} | {fmt_p(cell.p)} |')
    what = m.what
    lines = [f'{what[0].upper() + what[1:]} (mean over the seeds):', ''] + table + [
        '', 'Averaged over scenes and team sizes (each cell divided by its best): '
        + ', '.join(f'{a:g}: {x:.3f}' for a, x in zip(alphas, m.average)) + '.', '']
    return part, lines


def alpha_section(plan, rows, paper_folder=None):
    """Return (Claim, best alpha on average by voxels observed) of an alpha sweep
    (further_claims.alpha rendered)."""
    v = F.alpha(plan, rows)
    if v.untested:
        return Claim(v.title, v.verdict, v.untested), None
    lines, parts = [], []
    for m in v.metrics:
        if BY_KEY[m.metric].count != OBSERVED:
            continue  # the other counts: each scene's best alpha (report_measures)
        part, more = _alpha_metric_lines(v, m)
        parts.append(part)
        lines += more
    for m in v.metrics:
        if m.metric in ('voxels_observed', 'voxels_per_metre') and m.scenes:
            parts.append(f"each scene's best by {m.metric} [95 % bootstrap interval]: "
                         + ', '.join(f'{sc.scene} {sc.best:g} [{sc.lo:g}, {sc.hi:g}]'
                                     for sc in m.scenes))
    lines += [f'The goal cap (max_steps {v.max_steps}) stopped {v.capped} of the '
              f'{v.robots} robots of the sweep; every other robot stopped when no goal was left '
              f'that it could afford (or its battery ran out on the way).',
              '', 'Moves per robot, mean over the runs: '
              + '; '.join(f'{a:g}: ' + fmt(moves, 0) for a, moves in zip(v.alphas, v.moves))
              + '.',
              '', 'With reward_scale view a view of only unseen voxels is worth 1, so alpha is '
              'what such a view is worth in metres of travel (the paper: "the reward that has '
              'the same value for moving 1 meter or rotating by 180 degrees", i.e. 1/alpha of '
              'a new view). At small alpha the robots turn in place (the cheapest move) and see '
              'little; at large alpha they cross the local grid for the richest view and spend '
              'the battery on driving. Every robot spends its whole battery, so voxels per '
              'metre of battery ranks the alphas as voxels observed does; voxels per metre '
              'driven rewards the alphas that turn more and drive less.']
    return Claim(v.title, v.verdict, '; '.join(parts), lines), v.best_observed


def alpha_best_lines(v):
    """Return each scene's best alpha under every measure, with its bootstrap interval
    (further_claims.Alpha)."""
    if v.untested or not v.metrics:
        return []
    scenes = [s.scene for s in v.metrics[0].scenes]
    lines = ["Each scene's best alpha (its team sizes each divided by their best, averaged), "
             'with the 95 % percentile interval of the best alpha over '
             f'{F.ARGMAX_REPLICATES} bootstrap replicates (the seeds of every alpha and team '
             'size resampled; Generator seed '
             f'{F.BOOTSTRAP_SEED}) and the share of the replicates in which it is the best:', '',
             '| measure | ' + ' | '.join(scenes) + ' | on average over the scenes |',
             '|---|' + '---|' * len(scenes) + '---|']
    for m in v.metrics:
        by = {s.scene: s for s in m.scenes}
        cells = [f'{by[sc].best:g} [{by[sc].lo:g}, {by[sc].hi:g}] ({100 * by[sc].share:.0f} %)'
                 if sc in by else 'n/a' for sc in scenes]
        lines.append(f'| {m.what} | ' + ' | '.join(cells) + f' | {m.best:g} |')
    lines += ['', 'Per scene and team size, the best alpha and the alphas it does not beat '
              f'significantly (Welch p >= {C.SIGNIFICANCE} against the best):', '']
    for m in v.metrics:
        lines.append(f'- {m.what}: ' + '; '.join(
            f'{c.scene} {c.robots}: ' + ', '.join(f'{a:g}' for a in c.tied) for c in m.cells)
            + '.')
    return lines + ['']
