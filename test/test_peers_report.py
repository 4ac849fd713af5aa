"""The report's sections on decentralised coverage and roles, on crafted runs.csv rows with
hand-computed answers (experiments/report_peers.py)."""

from test_measures_report import row, SEEDS

from viscover_ros.experiments import report as REP
from viscover_ros.experiments import report_peers as RP


def peers_plan():
    teams = [{'name': 'central', 'strategy': 'coordinated', 'params': {}}]
    for name, rng, loss in (('peers_50m', 50.0, 0.0), ('peers_0m', 0.0, 0.0)):
        teams.append({'name': name, 'strategy': 'coordinated_plus',
                      'params': {'team_mode': 'decentralised', 'radio_range': rng,
                                 'radio_loss': loss}})
    return {'name': 'decentralised', 'file': 'd.yaml', 'robots': [2], 'seeds': SEEDS,
            'variants': [''], 'sweep': {}, 'params': {}, 'scenes': [{'name': 's1'}],
            'strategies': teams}


def peers_rows(share_50m):
    """central sees 1000 + 100 s voxels with seed s; peers_50m ``share_50m`` of that, seed by
    seed; peers_0m 20 % less. The radio figures are constant."""
    rows = []
    for s in SEEDS:
        base = 1000.0 + 100.0 * s
        radio = {'peer_bytes_per_view': 600.0, 'peer_view_share': 0.05,
                 'peer_bytes_sent': 8000, 'map_disagreement': 0.1, 'meetings_agreed': 3,
                 'agreement_s_median': 1.5}
        rows.append(row('s1', 2, 'central', s, voxels_observed=base, voxels_per_metre=base / 100,
                        voxels_full=base / 5))
        rows.append(row('s1', 2, 'peers_50m', s, voxels_observed=base * share_50m,
                        voxels_per_metre=base / 100, voxels_full=base / 5, **radio))
        rows.append(row('s1', 2, 'peers_0m', s, voxels_observed=base * 0.8,
                        voxels_per_metre=base / 100 * 0.8, voxels_full=base / 5 * 0.8,
                        **dict(radio, peer_bytes_sent=0, peer_bytes_per_view=0.0)))
    return rows


def test_each_radio_is_compared_with_the_central_team_seed_by_seed(tmp_path):
    lines = RP.peers_section(tmp_path, peers_plan(), peers_rows(0.96))
    text = '\n'.join(lines)
    # paired differences -0.04 (1000 + 100 s): mean -48 of 1200, sd 6.32, t(4) 2.776: the
    # interval -48 +- 7.85, in per cent of 1200 [-4.65, -3.35]; the 0 m radio's likewise
    assert '| s1 | 2 | 1200 | -4.0 [-4.7, -3.3] | -20.0 [-23.3, -16.7] |' in text
    assert 'within it in 1 of 1 cells, and the whole 95 % interval lies above -5 % in 1 of 1' \
        in text
    assert '| peers_50m | 50 m | 0 | 600 | 5.0 % | 4000 | 10.0 % | 3.0 | 1.50 |' in text
    assert (tmp_path / 'figures' / RP.FIGURE).stat().st_size > 10_000


def test_a_radio_short_of_the_target_is_said_so(tmp_path):
    text = '\n'.join(RP.target_lines(peers_plan(), peers_rows(0.94)))  # -6 [-7.0, -5.0]
    assert 'within it in 0 of 1 cells' in text and 'above -5 % in 0 of 1' in text


def test_the_roles_are_compared_with_the_area_team_of_their_mode(tmp_path):
    plan = peers_plan()
    plan['strategies'] = [{'name': f'{mode}_{role}', 'strategy': 'coordinated_plus',
                           'params': {'roles': role}}
                          for mode in ('central', 'peers') for role in ('area', 'mixed')]
    rows = []
    for s in SEEDS:
        for mode in ('central', 'peers'):
            rows.append(row('s1', 2, f'{mode}_area', s, voxels_observed=1000.0 + s,
                            voxels_full=200.0, mean_coverage=0.30, coverage_deviation=0.2))
            rows.append(row('s1', 2, f'{mode}_mixed', s, voxels_observed=(1000.0 + s) * 1.1,
                            voxels_full=220.0, mean_coverage=0.35, coverage_deviation=0.15))
    text = '\n'.join(RP.roles_section(tmp_path, plan, rows))
    assert text.count('| s1 | 2 | 1002 | +10.0 [+10.0, +10.0] |') == 2  # both modes
    assert '| s1 | 2 | 0.300 | +0.0500 [+0.0500, +0.0500] |' in text
    assert '| s1 | 2 | 0.200 | -0.0500 [-0.0500, -0.0500] |' in text
    assert RP.is_roles(plan) and not RP.is_roles(peers_plan()) and RP.is_peers(peers_plan())


def test_neither_section_is_taken_for_the_paper_grid():
    loaded = [('d', peers_plan(), [])]
    assert REP._roles(loaded)[0] is None
