"""REPORT.md's sections on the paper's two next steps: decentralised coverage, and roles.

For an experiment whose teams include decentralised ones (team_mode decentralised in a
strategy's params, config/experiments/decentralised.yaml): each decentralised team against
the central coordinated team of the same scene, team size and seeds (the same starts: paired
by seed, with 95 % intervals) by voxels observed at a spent battery, per metre driven, and
full voxels; what its radio carried (bytes per view against camera_sim's Observation, bytes
each robot sent), how far the robots' maps disagree at the end and how long robots took to
agree after they met; and a figure of coverage against range.

For an experiment of roles (a strategy's params name ``roles``, config/experiments/roles.yaml):
the quality and mixed teams of each team mode against the area team of that mode, by the
voxels observed, the full voxels, and the coverage of the full voxels (mean and deviation).
"""

import math
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt
import numpy as np

from viscover_ros.experiments import results as R
from viscover_ros.experiments.report_sections import fmt, pct
from viscover_ros.experiments.stats import paired

DECENTRALISED = 'decentralised'
BASELINE = 'central'  # the strategy label of the central coordinated team
MEASURES = (('voxels_observed', 'voxels observed at a spent battery'),
            ('voxels_per_metre', 'voxels observed per metre driven'),
            ('voxels_full', 'full voxels at a spent battery'))
TARGET_RANGE = 50.0  # [m] issue F: within TARGET_SHARE of the central team at this range
TARGET_SHARE = 0.05
UNLIMITED_AT = 100.0  # [m] where the figure draws an unlimited range
FIGURE = 'peers_range.png'


ROLE_MEASURES = (('voxels_observed', 'voxels observed at a spent battery', True),
                 ('voxels_full', 'full voxels at a spent battery', True),
                 ('mean_coverage', 'mean coverage of the full voxels (0.5 is LimCov)', False),
                 ('coverage_deviation', "deviation of the full voxels' coverage from 0.5",
                  False))


def is_roles(plan):
    """Return True when the plan compares roles."""
    return any('roles' in st.get('params', {}) for st in plan['strategies'])


def is_peers(plan):
    """Return True when the plan holds decentralised teams."""
    return any(st.get('params', {}).get('team_mode') == DECENTRALISED
               for st in plan['strategies'])


def _teams(plan):
    """Return [(label, range [m], loss)] of the decentralised teams, in the plan's order."""
    out = []
    for st in plan['strategies']:
        p = st.get('params', {})
        if p.get('team_mode') == DECENTRALISED:
            out.append((st['name'], float(p.get('radio_range', 50.0)),
                        float(p.get('radio_loss', 0.0))))
    return out


def _by_seed(rows, scene, robots, strategy, metric):
    return {r['seed']: r[metric] for r in rows
            if r['status'] == R.STATUS_OK and r['scene'] == scene and r['robots'] == robots
            and r['strategy'] == strategy and r[metric] is not None
            and math.isfinite(r[metric])}


def _range_text(m):
    return 'unlimited' if m > 1e5 else f'{m:g} m'


def _cell(c):
    """Return a relative difference with its interval, in per cent: '+1.2 [-0.4, +2.8]'."""
    if not math.isfinite(c.relative):
        return 'n/a'
    return f'{pct(c.relative)} [{pct(c.relative_lo)}, {pct(c.relative_hi)}]'


def _comparison(rows, scene, n, team, metric):
    return paired(_by_seed(rows, scene, n, team, metric),
                  _by_seed(rows, scene, n, BASELINE, metric))


def measure_lines(plan, rows, metric, title):
    """Return the Markdown table of ``metric``: each decentralised team against the central
    team, per scene and team size (relative difference in per cent, 95 % interval)."""
    teams = _teams(plan)
    lines = [f'**{title}**, relative to the central coordinated team (%, paired by seed, '
             '95 % interval):', '',
             '| scene | robots | central | ' + ' | '.join(t[0] for t in teams) + ' |',
             '|---|---|---|' + '---|' * len(teams)]
    for s in plan['scenes']:
        for n in plan['robots']:
            base = _by_seed(rows, s['name'], n, BASELINE, metric)
            mean = fmt(float(np.mean(list(base.values()))), 0 if metric != 'voxels_per_metre'
                       else 1) if base else 'n/a'
            cells = [_cell(_comparison(rows, s['name'], n, t[0], metric)) for t in teams]
            lines.append(f'| {s["name"]} | {n} | {mean} | ' + ' | '.join(cells) + ' |')
    return lines + ['']


def radio_lines(plan, rows):
    """Return the Markdown table of what each decentralised team's radio carried."""
    lines = ['**What the radio carried** (means over scenes, team sizes and seeds):', '',
             '| team | range | loss | bytes per view | of the Observation | bytes per robot '
             '| maps disagree at the end | meetings agreed | median time to agree [s] |',
             '|---|---|---|---|---|---|---|---|---|']
    for label, rng, loss in _teams(plan):
        rs = [r for r in rows if r['strategy'] == label and r['status'] == R.STATUS_OK]

        def mean(col, rs=rs):
            v = [r[col] for r in rs if r[col] is not None and math.isfinite(r[col])]
            return float(np.mean(v)) if v else math.nan

        per_robot = [r['peer_bytes_sent'] / r['robots'] for r in rs
                     if r['peer_bytes_sent'] is not None]
        lines.append(f'| {label} | {_range_text(rng)} | {loss:g} | '
                     f'{fmt(mean("peer_bytes_per_view"), 0)} | '
                     f'{fmt(100 * mean("peer_view_share"), 1)} % | '
                     f'{fmt(float(np.mean(per_robot)) if per_robot else math.nan, 0)} | '
                     f'{fmt(100 * mean("map_disagreement"), 1)} % | '
                     f'{fmt(mean("meetings_agreed"), 1)} | '
                     f'{fmt(mean("agreement_s_median"), 2)} |')
    return lines + ['']


def target_lines(plan, rows):
    """Return the lines on issue F's target: at 50 m, within 5 % of the central team in
    voxels observed at a spent battery."""
    near = [t for t in _teams(plan) if t[1] == TARGET_RANGE and t[2] == 0.0]
    if not near:
        return []
    label = near[0][0]
    cells, held, inside = [], 0, 0
    for s in plan['scenes']:
        for n in plan['robots']:
            c = _comparison(rows, s['name'], n, label, 'voxels_observed')
            if not math.isfinite(c.relative):
                continue
            cells.append(f'{s["name"]} {n} robots {_cell(c)}')
            held += abs(c.relative) <= TARGET_SHARE
            inside += c.relative_lo >= -TARGET_SHARE
    total = len(cells)
    return [f'**Target: a {TARGET_RANGE:g} m radio within {100 * TARGET_SHARE:g} % of the '
            f'central team** in voxels observed at a spent battery: the mean is within it in '
            f'{held} of {total} cells, and the whole 95 % interval lies above '
            f'-{100 * TARGET_SHARE:g} % in {inside} of {total} ({"; ".join(cells)}).', '']


def figure(folder, plan, rows):
    """Draw voxels observed against radio range, relative to the central team, one panel per
    scene (lossless solid, lossy dashed, a colour per team size); return its path."""
    teams = _teams(plan)
    scenes = [s['name'] for s in plan['scenes']]
    fig, axes = plt.subplots(1, len(scenes), figsize=(4.2 * len(scenes), 3.6), squeeze=False)
    for ax, scene in zip(axes[0], scenes):
        for k, n in enumerate(plan['robots']):
            for loss, style in ((0.0, '-'), (0.3, '--')):
                pts = sorted((min(rng, UNLIMITED_AT), _comparison(rows, scene, n, lab,
                                                                   'voxels_observed'))
                             for lab, rng, ls in teams if ls == loss)
                pts = [(x, c) for x, c in pts if math.isfinite(c.relative)]
                if not pts:
                    continue
                x = [p[0] for p in pts]
                y = [100 * p[1].relative for p in pts]
                err = [[100 * (p[1].relative - p[1].relative_lo) for p in pts],
                       [100 * (p[1].relative_hi - p[1].relative) for p in pts]]
                ax.errorbar(x, y, yerr=err, fmt=style + 'o', ms=3, capsize=2,
                            color=f'C{k}', label=f'{n} robots, loss {loss:g}')
        ax.axhline(0.0, color='k', lw=0.8)
        ax.axhspan(-100 * TARGET_SHARE, 100 * TARGET_SHARE, color='0.9', zorder=0)
        ax.set_xticks([0, 10, 20, 50, UNLIMITED_AT], ['0', '10', '20', '50', 'unl.'])
        ax.set_title(scene)
        ax.set_xlabel('radio range [m]')
        ax.set_ylabel('voxels observed vs central [%]')
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    out = Path(folder) / 'figures' / FIGURE
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def peers_section(folder, plan, rows):
    """Return the report's lines for a decentralised experiment (and draw its figure)."""
    fig = figure(folder, plan, rows)
    lines = [f'## Decentralised coverage (`{folder}`)', '',
             f'Produced by `viscover experiment {plan["file"]} --out {folder}`; figure: '
             f"`{fig}`. Each decentralised team decides with coordinated_plus on each robot's "
             'own map (core/peers.py); `central` is the central coordinated team, '
             '`central_plus` central coordinated_plus. A range of 0 is each robot alone '
             "(uncoordinated's decisions, exactly); an unlimited lossless radio is "
             "central_plus's decisions, exactly (test/test_peers.py).", '']
    lines += target_lines(plan, rows)
    for metric, title in MEASURES:
        lines += measure_lines(plan, rows, metric, title)
    return lines + radio_lines(plan, rows)


def _role_cell(c, relative):
    if relative:
        return _cell(c)
    if not math.isfinite(c.diff):
        return 'n/a'
    return f'{c.diff:+.4f} [{c.lo:+.4f}, {c.hi:+.4f}]'


def roles_section(folder, plan, rows):
    """Return the report's lines for an experiment of roles: in each team mode (the strategy
    labels' prefix before '_'), each team against that mode's area team, paired by seed."""
    modes = {}
    for st in plan['strategies']:
        mode, _, role = st['name'].partition('_')
        modes.setdefault(mode, []).append((st['name'], role))
    lines = [f'## Roles (`{folder}`)', '',
             f'Produced by `viscover experiment {plan["file"]} --out {folder}`. Area robots '
             "plan on eq. 13's gain (the paper's), quality robots on the coverage of voxels "
             'already seen only (core/fusion.py); a mixed team takes them in turn. Each team '
             "against the area team of its mode (paired by seed, 95 % interval): counts in "
             'per cent, coverage as a difference.', '']
    for metric, title, relative in ROLE_MEASURES:
        for mode, teams in modes.items():
            base = next((name for name, role in teams if role == 'area'), None)
            others = [(name, role) for name, role in teams if name != base]
            if base is None or not others:
                continue
            lines += [f'**{title}**, {mode}:', '',
                      f'| scene | robots | {base} | '
                      + ' | '.join(name for name, _ in others) + ' |',
                      '|---|---|---|' + '---|' * len(others)]
            for sc in plan['scenes']:
                for n in plan['robots']:
                    b = _by_seed(rows, sc['name'], n, base, metric)
                    mean = (fmt(float(np.mean(list(b.values()))), 0 if relative else 3)
                            if b else 'n/a')
                    cells = [_role_cell(paired(_by_seed(rows, sc['name'], n, name, metric), b),
                                        relative) for name, _ in others]
                    lines.append(f'| {sc["name"]} | {n} | {mean} | ' + ' | '.join(cells)
                                 + ' |')
            lines.append('')
    return lines
