"""REPORT.md: whether each claim of the paper holds here, rendered from the results folders.

claims.py and further_claims.py evaluate every claim on runs.csv (nothing is tuned to make a
claim hold); this module renders each verdict as a Claim (its verdict, a one-sentence summary
and the Markdown lines with the numbers that back it) and writes the report: the setup, the
paper's figures and table, the claims, what lies beyond the paper, and how every verdict moves
with the setting. The sections that are not claims are report_sections.py's, the claims under
every measure report_measures.py's and the alpha sweep's report_alpha.py's.
"""

import math
from pathlib import Path

from viscover_ros.experiments import claims as C
from viscover_ros.experiments import further_claims as F
from viscover_ros.experiments import report_measures as M
from viscover_ros.experiments.claims import (
    ROTATION_DEFINITIONS,
    ROTATION_RATIO,
    ROTATION_TOLERANCE,
    SIGNIFICANCE,
    UNTESTED,
)
from viscover_ros.experiments.measures import BY_KEY
from viscover_ros.experiments.report_alpha import alpha_best_lines, alpha_section
from viscover_ros.experiments.report_peers import is_peers, is_roles, peers_section, roles_section
from viscover_ros.experiments.report_sections import (
    battery_lines,
    Claim,
    fmt,
    fmt_param,
    pct,
    pct0,
    robustness_lines,
    ros_lines,
    setup_lines,
    sweep_timing,
    table_i_lines,
)
from viscover_ros.experiments.stats import fmt_p
from viscover_ros.experiments.summary import metric_table, plan_rows, summarise, table_i_robots
from viscover_ros.util import atomic, outputs

SENSITIVITY_PREFIX = 'sensitivity_'  # experiment names of the sensitivity grids
OFFSET_NAME = 'table1_offset'  # the experiment of Table I with the lattice shifted


# ------------------------------------------------- 1. coordinated beats the others


def _shortfall(cell, versus):
    """Return the reason, in words, why coordinated is not better than versus.other."""
    c, o = versus.test, versus.other
    if not math.isfinite(c.p):
        why = (f'not testable: {c.n_a} and {c.n_b} runs with a value (a run '
               f'that drove no distance has none)')
    elif c.diff <= 0:
        why = f'coordinated is lower ({fmt(c.mean_a)} vs {fmt(c.mean_b)})'
    else:
        why = (f'coordinated is higher by {fmt(c.diff)} but within noise '
               f'(p = {fmt_p(c.p)})')
    if versus.overlap is not None:
        ov_a, ov_b = versus.overlap
        why += (f"; the uncoordinated robots' views overlap by "
                f'{pct0(ov_b)} (coordinated: {pct0(ov_a)}), the most a '
                f'shared map can save')
    if versus.observed is not None:
        top = versus.top
        why += (f'; both observe {100 * versus.observed / top:.0f} % or more '
                f'of the most any run saw on {cell.scene} ({top} voxels): the scene '
                f'saturates, so voxels per metre measures the distance '
                f'driven, not the coordination')
    return f'- {cell.scene}, {cell.robots} robots, vs {o}: {why}.'


def claim_coordinated_best(plan, rows):
    """Return claim 1 (claims.coordinated_best) rendered as a Claim."""
    v = C.coordinated_best(plan, rows)
    if v.untested:
        return Claim(v.title, v.verdict, v.untested)
    head = '| scene | robots | coordinated | ' + ' | '.join(
        f'{o} | diff. [95 % CI] | p' for o in v.others) + ' |'
    lines = [head, '|---|---|---|' + '---|---|---|' * len(v.others)]
    fails, identical = [], []
    for cell in v.cells:
        cells = [f'{fmt(cell.mean)} ± {fmt(cell.se)}']
        for versus in cell.versus:
            c = versus.test
            if versus.same_algorithm:
                identical.append((cell.scene, versus.identical))
                cells.append(f'{fmt(c.mean_b)} | (one robot: the same algorithm) | –')
                continue
            cells.append(f'{fmt(c.mean_b)} | {fmt(c.diff)} [{fmt(c.lo)}, {fmt(c.hi)}] | '
                         f'{fmt_p(c.p)}')
            if not versus.holds:
                fails.append(_shortfall(cell, versus))
        lines.append(f'| {cell.scene} | {cell.robots} | ' + ' | '.join(cells) + ' |')
    summary = (f'coordinated is significantly better (p < {SIGNIFICANCE}) in {v.n_ok} of '
               f'{v.n_all} comparisons; scenes where it is at every team size: '
               f'{", ".join(v.good_scenes) if v.good_scenes else "none"}')
    lines += [''] + (['Where it does not hold:'] + fails if fails else [])
    for sc, same in identical:
        verdict_1 = 'identical, as they must be' if same else 'NOT identical: a bug'
        lines.append(f'- {sc}, 1 robot: coordinated and uncoordinated are the same algorithm '
                     f'(one map); their runs are {verdict_1}.')
    return Claim(v.title, v.verdict, summary, lines)


# ------------------------------------------------- 2. voxels per metre falls with robots


def claim_falls_with_robots(plan, rows):
    """Return claim 2 (claims.falls_with_robots) rendered as a Claim."""
    v = C.falls_with_robots(plan, rows)
    if v.untested:
        return Claim(v.title, v.verdict, v.untested)
    robots = v.robots
    lines = ['| scene | strategy | ' + ' | '.join(f'{n} robots' for n in robots)
             + ' | slope per robot [95 % CI] | p | falls at every step |',
             '|---|---|' + '---|' * len(robots) + '---|---|---|']
    fails = []
    for s in v.series:
        lines.append(f'| {s.scene} | {s.strategy} | ' + ' | '.join(fmt(m) for m in s.means)
                     + f' | {fmt(s.slope)} [{fmt(s.lo)}, {fmt(s.hi)}] | {fmt_p(s.p)} | '
                     f'{"yes" if s.falls else "no"} |')
        for n1, n2, a, b in s.steps:
            if not b < a:
                fails.append(f'- {s.scene}, {s.strategy}: from {n1} to {n2} robots it rises '
                             f'from {fmt(a)} to {fmt(b)}.')
    summary = f'falls at every added robot in {v.n_ok} of {v.n_all} (scene, strategy) series'
    lines += [''] + (['Where it does not fall:'] + fails if fails else [])
    return Claim(v.title, v.verdict, summary, lines)


# ------------------------------------------------- 3. coverage closest to 0.5 (Table I)


def claim_coverage_closest(plan, rows):
    """Return claim 3 (claims.coverage_closest) rendered as a Claim."""
    v = C.coverage_closest(plan, rows)
    if v.untested:
        return Claim(v.title, v.verdict, v.untested)
    names = v.names
    lines = ['| scene | ' + ' | '.join(f'{o} deviation (mean coverage)' for o in names)
             + ' | closest | coordinated vs the closest other: p |',
             '|---|' + '---|' * len(names) + '---|---|']
    fails = []
    for s in v.scenes:
        lines.append(f'| {s.scene} | ' + ' | '.join(
            f'{fmt(s.means[o], 4)} ({fmt(s.coverage[o], 4)})' for o in names)
            + f' | {s.best} | {fmt_p(s.test.p)} |')
        if not s.holds:
            noise = ('the difference is within noise' if not s.test.p < SIGNIFICANCE
                     else 'the difference is significant')
            fails.append(f'- {s.scene}: {s.best} is closer ({fmt(s.means[s.best], 4)} vs '
                         f'coordinated {fmt(s.means["coordinated"], 4)}); {noise} (p = '
                         f'{fmt_p(s.test.p)}).')
    n = len(plan['scenes'])
    if v.verdict == C.NOISE:
        summary = (f"no scene's comparison is significant (p "
                   f'{_p_range(s.test.p for s in v.scenes)}, none below {SIGNIFICANCE}), so the '
                   f'data show no difference between the strategies: which one is closest '
                   f'(coordinated on {v.n_ok} of {n} scenes) is sampling noise')
    else:
        summary = (f'coordinated is significantly the closest to 0.5 on {v.n_closer} of {n} '
                   f'scenes and the closest on {v.n_ok}; {n - v.n_significant} of {n} '
                   f'comparisons are within noise')
    lines += [''] + (['Where coordinated is not the closest:'] + fails if fails else [])
    lines += ['', f"In the paper's own Table I coordinated is the closest on "
              f'{len(v.paper_ok)} of {len(v.paper_best)} maps ({", ".join(v.paper_ok) or "none"}'
              '); elsewhere the closest is ' + '; '.join(
                  f'{b} on {m}' for m, b in v.paper_best.items() if b != 'coordinated') + '.',
              'The deviation is |mean coverage - 0.5| of each run, averaged over the seeds; the '
              'mean coverage (in brackets) is the mean psi over the full voxels of the team.']
    return Claim(v.title, v.verdict, summary, lines)


def _p_range(ps):
    """Return the range of finite p-values as text ('0.27-0.34', or one value), or n/a."""
    ps = sorted(p for p in ps if p is not None and math.isfinite(p))
    if not ps:
        return 'n/a'
    return fmt_p(ps[0]) if ps[0] == ps[-1] else f'{fmt_p(ps[0])}-{fmt_p(ps[-1])}'


# ------------------------------------------------- 4. three times more rotations


def _ratio_text(x):
    return 'infinite (none for random)' if x == math.inf else fmt(x)


def claim_rotations(plan, rows):
    """Return claim 4 (claims.rotations) rendered as a Claim."""
    v = C.rotations(plan, rows)
    if v.untested:
        return Claim(v.title, v.verdict, v.untested)
    randoms = v.randoms
    lines = ['| scene | robots | rotations coordinated | ' + ' | '.join(
        f'{r} | ratio' for r in randoms) + ' | in place coordinated | '
        + ' | '.join(f'{r}' for r in randoms) + ' |',
        '|---|---|---|' + '---|---|' * len(randoms) + '---|' + '---|' * len(randoms)]
    for cell in v.cells:
        cells = [fmt(cell.coordinated, 1)] + [x for m, ratio, _ in cell.randoms
                                              for x in (fmt(m, 1), fmt(ratio))]
        ip = [fmt(cell.in_place, 1)] + [fmt(in_place, 1) for _, _, in_place in cell.randoms]
        lines.append(f'| {cell.scene} | {cell.robots} | ' + ' | '.join(cells + ip) + ' |')
    lines += ['', 'The ratio coordinated / random over all runs, by definition of a rotation:',
              '', '| definition | ' + ' | '.join(f'vs {r}' for r in randoms) + ' |',
              '|---|' + '---|' * len(randoms)]
    for key, what in ROTATION_DEFINITIONS:
        lines.append(f'| {what} | ' + ' | '.join(_ratio_text(x) for x in v.ratios[key]) + ' |')
    summary = (f'coordinated robots make {fmt(v.pooled)} times as many goals that change '
               f"heading as the paper's random (the claim: about {ROTATION_RATIO:g}, taken as "
               f'within {ROTATION_TOLERANCE:g}); {v.within} of {v.cells_compared} cells are '
               f'within it; under the other readings the ratio is '
               + ', '.join(f'{_ratio_text(v.ratios[k][0])} ({k})'
                           for k, _ in ROTATION_DEFINITIONS[1:])
               + f'; the readings within 3 +- 1: {", ".join(v.readings) or "none"}')
    lines += ['', f'Coordinated robots make {fmt(v.moves_ratio)} times as many moves as random '
              f'ones (many of them turns in place, which a turn_energy of '
              f'{fmt_param(v.turn_energy)} m/rad makes cheap but not free); '
              f"the paper's random reaches each goal facing its direction of travel, so it "
              f'changes heading whenever it travels in a new direction, and never turns in '
              f"place (its goals are other cells). random_heading (SPEC.md's random) draws "
              f'the heading too.']
    return Claim(v.title, v.verdict, summary, lines)


# ------------------------------------------------- beyond the paper: a strategy's gain


def gain_section(plan, rows, strategy='coordinated_plus', baseline='coordinated'):
    """Return (Claim, relative gain estimate dict) of ``strategy`` over ``baseline``
    (further_claims.gain rendered)."""
    v = F.gain(plan, rows, strategy, baseline)
    if v.untested:
        return Claim(v.title, v.verdict, v.untested), v.estimates
    lines = [f'| scene | robots | {baseline} | {strategy} | Welch diff. [95 % CI] | relative '
             f'[95 % CI] | p | paired by seed: diff. [95 % CI] |',
             '|---|---|---|---|---|---|---|---|']
    for cell in v.cells:
        c, pc = cell.test, cell.paired
        lines.append(f'| {cell.scene} | {cell.robots} | {fmt(c.mean_b)} | {fmt(c.mean_a)} | '
                     f'{fmt(c.diff)} [{fmt(c.lo)}, {fmt(c.hi)}] | {pct(c.relative)} % '
                     f'[{pct(c.relative_lo)}, {pct(c.relative_hi)}] | '
                     f'{fmt_p(c.p)} | {fmt(pc.diff)} [{fmt(pc.lo)}, {fmt(pc.hi)}] |')
    m = v.estimates['multi']
    summary = (f'with 2 or more robots, {BY_KEY[v.measure].what} differs by {pct(m[0])} % '
               f"(bootstrap 95 % CI [{pct(m[1])}, {pct(m[2])}] %) from {baseline}'s, "
               f'averaged over scenes and team sizes; the Welch 95 % interval of the '
               f'difference lies above 0 in {v.positive} and below 0 in {v.negative} of '
               f'{len(v.cells)} cells')
    s1 = v.estimates['single']
    one = (f'; with 1 robot (no one to coordinate with: only the move cost can differ): '
           f'{pct(s1[0])} % [{pct(s1[1])}, {pct(s1[2])}]' if v.has_single else '')
    lines += ['', f'Mean relative difference over the cells with 2 or more robots: '
              f'{pct(m[0])} % [{pct(m[1])}, {pct(m[2])}]{one} (bootstrap '
              f'percentile intervals, resampling the seeds within each cell; Generator seed '
              f'{F.BOOTSTRAP_SEED}).',
              'The paired intervals use that a seed gives both strategies the same start poses '
              'and noise streams.']
    return Claim(v.title, v.verdict, summary, lines), v.estimates


# ------------------------------------------------- the verdicts against the setting


SENSITIVITY_CLAIMS = (claim_coordinated_best, claim_falls_with_robots, claim_coverage_closest,
                      claim_rotations)


def _restricted(plan, robots, strategies):
    """Return a copy of ``plan`` limited to these team sizes and strategies."""
    out = dict(plan)
    out['robots'] = [n for n in plan['robots'] if n in robots]
    out['strategies'] = [s for s in plan['strategies'] if s['name'] in strategies]
    return out


def _setting_text(plan):
    return ', '.join(f'{k} = {fmt_param(v)}' for k, v in sorted(plan['params'].items())) \
        or 'the default setting'


def sensitivity_lines(paper, others):
    """Return (lines, verdict rows) of how each claim's verdict moves with the setting.

    paper: (folder, plan, rows) of the default grid; others: [(folder, plan, rows)] of the
    sensitivity grids (the same scenes and strategies, fewer team sizes, one setting changed).
    The default grid is restricted to the same team sizes and strategies, so each row is
    computed on the same cells.
    """
    if not others:
        return [], []
    robots = others[0][1]['robots']
    strategies = [s['name'] for s in others[0][1]['strategies']]
    titles = [f(paper[1], paper[2]).title for f in SENSITIVITY_CLAIMS]
    lines = ['| setting | ' + ' | '.join(f'claim {k}' for k in range(1, len(titles) + 1))
             + ' |', '|---|' + '---|' * len(titles)]
    table = []
    settings = [('default (paper.yaml, robots ' + ', '.join(map(str, robots)) + ')',
                 _restricted(paper[1], robots, strategies), paper[2])]
    settings += [(f'`{o[1]["name"]}`: {_setting_text(o[1])}', o[1], o[2]) for o in others]
    for label, plan, rows in settings:
        claims = [f(plan, rows) for f in SENSITIVITY_CLAIMS]
        table.append((label, claims))
        lines.append(f'| {label} | ' + ' | '.join(
            f'**{c.verdict}**: {"; ".join(c.summary.split("; ")[:2])}' for c in claims) + ' |')
    lines = ['Claims: ' + '; '.join(f'{k}. {t}' for k, t in enumerate(titles, 1)) + '.', '',
             'Each verdict computed on the same cells (robots ' + ', '.join(map(str, robots))
             + '; strategies ' + ', '.join(strategies) + '; 10 seeds), the setting changed one '
             "at a time, by the paper's measure (voxels observed per metre driven):", ''] + lines
    return lines, table


# ------------------------------------------------- the report


def _claim_block(k, claim):
    return [f'### {k}. {claim.title}: **{claim.verdict}**', '', claim.summary[0].upper()
            + claim.summary[1:] + '.', ''] + claim.lines + ['']


def _paper_figures(folder, plan, rows, summary, offset):
    """Return the paper experiment's setup, figures and tables (before its claims)."""
    lines = ['## Setup', ''] + setup_lines(plan, rows) + ['']
    lines += sweep_timing(folder, plan, rows) + ['']
    lines += [f'Produced by `viscover experiment {plan["file"]} --out {folder}`.', '']
    lines += ["## Voxels observed per metre (the paper's Fig. 4)", '',
              'Mean ± standard error over the seeds; figure: '
              f'`{folder}/figures/fig4_voxels_per_metre.png`.', '']
    lines += metric_table(plan, summary, 'voxels_per_metre') + ['']
    lines += ['## Fig. 4 under both denominators and on surfaces', '',
              "Beside the paper's measure: the voxels observed, the full voxels (the surfaces "
              'seen) and the voxels a camera on the ground could see (without the voxel centres '
              'below the terrain that the view cones sweep), each per metre driven, at a spent '
              'battery and per metre of battery (driving and turning). Mean ± standard error '
              f'over the seeds; figure: `{folder}/figures/fig4_measures.png`.', '']
    lines += M.fig4_lines(plan, rows, summary)
    t1 = table_i_robots(plan)
    lines += [f"## Average coverage deviation from 0.5, {t1} robots (the paper's Table I)", '']
    lines += metric_table(plan, summary, 'coverage_deviation', 4, robots=t1) + ['']
    lines += ['With its noise: mean ± standard error over the seeds'
              + (f', and the same cells with the voxel lattice shifted by half a voxel '
                 f'(`{offset[0]}`, `viscover experiment {offset[1]["file"]}`)'
                 if offset is not None else '') + ':', '']
    lines += table_i_lines(plan, rows, offset[1:] if offset is not None else None) + ['']
    lines += ['## How well the surfaces are seen', '',
              'Mean coverage (mean psi over the full voxels), mean ± standard error over the '
              'seeds:', '']
    lines += metric_table(plan, summary, 'mean_coverage', 4) + ['']
    lines += ['## Batteries and localisation', '']
    lines += battery_lines(plan, rows) + ['']
    return lines


def _paper_sections(folder, plan, rows, offset):
    """Return (lines, verdicts, verdicts under every measure (report_measures.evaluate)) of the
    paper experiment: figures, claims, beyond the paper."""
    claims = [claim_coordinated_best(plan, rows), claim_falls_with_robots(plan, rows),
              claim_coverage_closest(plan, rows), claim_rotations(plan, rows)]
    gain, _ = gain_section(plan, rows)
    measured = M.evaluate(plan, rows)
    for claim, more in ((claims[0], M.best_lines(measured['best'])),
                        (claims[1], M.falls_lines(measured['falls'])),
                        (gain, M.gain_lines(measured['gain']))):
        if more and not claim.verdict == UNTESTED:
            claim.lines += [''] + more
    summary = summarise(plan, rows)
    verdicts = [(c.title, c.verdict, c.summary) for c in claims + [gain]]
    lines = _paper_figures(folder, plan, rows, summary, offset)
    lines += ["## The paper's claims", '']
    for k, c in enumerate(claims, 1):
        lines += _claim_block(k, c)
    lines += ['## Beyond the paper: coordinated_plus', '',
              'coordinated_plus discounts, for every other robot, the voxels expected to be '
              'seen from the goals already handed out (until those views arrive) and costs '
              'moves by their path length on the occupancy grid. Same experiment, same '
              'seeds, same start poses.', '']
    lines += _claim_block(len(claims) + 1, gain)
    lines += ["Overlap: the share of the robots' observed voxels that another robot "
              'observed too (what coordination can save), mean ± s.e.:', '']
    lines += metric_table(plan, summary, 'overlap', 3) + ['']
    lines += ['## Robustness: failed runs, bumps and stuck robots', '',
              'A robot that makes no progress to its goal (stuck_moves moves, or '
              'progress_timeout seconds) blacklists it and the cells around it.', '']
    lines += robustness_lines(plan, rows) + ['']
    rl = ros_lines(folder)
    if rl:
        lines += ['## The ROS 2 graph against the headless runs', ''] + rl + [
            '', f'Produced by `viscover experiment {plan["file"]} --out {folder} --engine '
            f'ros --runs K`.', '']
    return lines, verdicts, measured


def _alpha_sections(folder, plan, rows, paper, k):
    """Return (lines, verdict, further_claims.Alpha) of an alpha sweep, its claim numbered
    ``k``."""
    claim, _ = alpha_section(plan, rows, paper[0] if paper is not None else None)
    lines = ['## Tuning alpha', '', f'Produced by `viscover experiment {plan["file"]} '
             f'--out {folder}`; figure: `{folder}/figures/alpha_voxels_per_metre.png`. '
             + ' '.join(sweep_timing(folder, plan)), '',
             f'The table gives the voxels observed per metre (mean over the seeds) of '
             f'{plan["strategies"][0]["name"]} for each alpha; every other parameter as '
             f'above.', '']
    lines += _claim_block(k, claim)
    v = F.alpha(plan, rows)
    lines += alpha_best_lines(v)
    return lines, (claim.title, claim.verdict, claim.summary), v


def _other_sections(folder, plan, rows):
    """Return the lines of an experiment that is none of the report's own."""
    summary = summarise(plan, rows)
    lines = [f'## {plan["name"]} (`{folder}`)', ''] + setup_lines(plan, rows) + ['']
    lines += metric_table(plan, summary, 'voxels_per_metre') + ['']
    for st in C.strategy_names(plan):
        if st != 'coordinated':
            claim, _ = gain_section(plan, rows, st)
            if claim.verdict != UNTESTED:
                lines += [f'### {claim.title}: **{claim.verdict}**', '',
                          claim.summary + '.', ''] + claim.lines + ['']
                lines += M.gain_lines(M.gains(plan, rows, st))
    return lines


def _roles(loaded):
    """Return (paper, alpha, sensitivity grids, offset) among the loaded (folder, plan, rows):
    which folder is which part of the report (None or [] where there is none)."""
    alpha = next(((f, p, r) for f, p, r in loaded if 'alpha' in p.get('sweep', {})), None)
    sensitivity = [x for x in loaded if x[1]['name'].startswith(SENSITIVITY_PREFIX)]
    offset = next((x for x in loaded if x[1]['name'] == OFFSET_NAME), None)
    paper = next(((f, p, r) for f, p, r in loaded if 'alpha' not in p.get('sweep', {})
                  and (f, p, r) not in sensitivity and (f, p, r) is not offset
                  and not is_peers(p) and not is_roles(p)), None)
    return paper, alpha, sensitivity, offset


def write_report(folders, out):
    """Write the reproduction report of results folders (paper, alpha, others) to ``out``."""
    folders = [Path(f) for f in folders]
    loaded = []
    for f in folders:
        plan, rows, _ = plan_rows(f)
        loaded.append((f, plan, rows))
    paper, alpha, sensitivity, offset = _roles(loaded)
    cmd_folders = ' '.join(str(f) for f in folders)
    lines = ['# Reproduction report: Visual Coverage Using Autonomous Mobile Robots (SSRR 2013)',
             '', f'Generated by `viscover plot {cmd_folders}` from the results folders; do not '
             f'edit by hand. Regenerate after re-running the experiments.', '']
    verdicts, measured, alpha_v = [], None, None
    if paper is not None:
        more, verdicts, measured = _paper_sections(*paper, offset)
        lines += more
    if alpha is not None:
        more, verdict, alpha_v = _alpha_sections(*alpha, paper, len(verdicts) + 1)
        lines += more
        verdicts.append(verdict)
    if paper is not None and sensitivity:
        sl, _ = sensitivity_lines(paper, sensitivity)
        lines += ['## Sensitivity of every verdict', '',
                  'Produced by `viscover experiment config/experiments/sensitivity_NAME.yaml '
                  '--out results/sensitivity_NAME` for each setting below.', ''] + sl + ['']
    for folder, plan, rows in loaded:
        if paper is not None and folder == paper[0] or alpha is not None and folder == alpha[0]:
            continue
        if (folder, plan, rows) in sensitivity or (offset is not None and folder == offset[0]):
            continue
        if is_roles(plan):
            lines += roles_section(folder, plan, rows)
        elif is_peers(plan):
            lines += peers_section(folder, plan, rows)
        else:
            lines += _other_sections(folder, plan, rows)
    head = ['## Verdicts', '', '| claim | verdict | in numbers |', '|---|---|---|']
    head += [f'| {t} | **{v}** | {s} |' for t, v, s in verdicts]
    if measured is not None:
        head += ['', '### Under every measure', '',
                 'The claims about voxels per metre, judged by each count (voxels observed, full '
                 'voxels, voxels above the terrain) per metre driven, at a spent battery and per '
                 "metre of battery. The first row is the paper's measure, the one the verdicts "
                 'above are judged by, as every verdict of the report was before issue 20. '
                 'Table I (coverage of the full voxels) and the rotations do not depend on the '
                 'measure.', '']
        head += M.verdict_lines(measured, alpha_v)
    lines[4:4] = head + ['']
    # the mark that lets a later `viscover plot` replace this file (util.outputs)
    lines += ['', f'<!-- {outputs.file_mark("report")} -->']
    atomic.write_text(out, '\n'.join(lines) + '\n')
    return out
