"""One next-goal decision (local grid, whole map) beside the baseline's, and their agreement."""

import time

import numpy as np

from viscover_ros.bench.config import AGREEMENT_TOL, median_time, PAPER_LOCAL_CELLS
from viscover_ros.bench.scenes import plain_grid
from viscover_ros.util.errors import ViscoverError


def bench_decision(scene, params, kind, views, cfg, base, rng):
    """Return the fast and baseline figures of one decision (kind 'local' or 'map')."""
    from viscover_ros.core.controller import CoverageController

    # every candidate is weighed, as by the baseline: no battery limit cuts the far ones off
    q = dict(params, candidates=kind, local_grid_cells=PAPER_LOCAL_CELLS, max_travel=1e12)
    ctrl = CoverageController.from_params(scene, q)
    origin, size, dims = plain_grid(scene)
    cam = base.PlainCamera.from_params(q)
    pmap = base.PlainMap(scene.grid.n_voxels)
    planner = base.PlainPlanner(origin, size, dims, scene.occupancy.free, q)

    def fuse(k):
        pose, pts = views[k % len(views)]
        ctrl.observe(0, pose, pts)
        psi, empty, _ = base.observe(cam.centre(pose[0], pose[1]), base.axis_of(pose[2]), pts,
                                     origin, size, dims, cam, planner.centres)
        pmap.fuse(psi, empty)

    for k in range(len(views)):
        fuse(k)
    pose = views[0][0]
    # a decision follows a fusion (as in an episode), so each timed run has one new
    # observation in the map: the gain is brought up to date inside the timed call
    step = iter(range(len(views), 10**9))
    decision = None

    def decide(_):
        nonlocal decision
        decision = ctrl.next_goal(0, pose)

    # the first decision of a controller also computes the cached mask spectra of its window
    # shape: reported as the cold time, left out of the median (a controller lives long)
    t0 = time.perf_counter()
    decide(None)
    cold = time.perf_counter() - t0

    def fuse_and_forget():
        fuse(next(step))
        ctrl.planner.fields.forget()

    # a decision whose reward field is computed whole (none kept from the last decision) ...
    t_full, _ = median_time(decide, cfg.repeat, cfg.timing_budget, setup=fuse_and_forget)
    # ... and as a controller decides: the field of the last decision updated where the new
    # observation changed the gain, when that is cheaper (core.fields)
    t_fast, runs = median_time(decide, cfg.repeat, cfg.timing_budget,
                               setup=lambda: fuse(next(step)))
    if decision is None:
        raise ViscoverError(f'{scene.source}: no candidate from the decision pose')
    fast = {'ms': 1e3 * t_fast, 'runs': runs, 'cold_ms': 1e3 * cold, 'full_ms': 1e3 * t_full,
            'candidates': decision.candidates,
            'candidates_per_s': decision.candidates / t_fast,
            'goal': [decision.cell[0], decision.cell[1], decision.heading]}

    # the baseline: the same map (its own fusion), its own candidates, per-candidate rewards
    t0 = time.perf_counter()
    gain = pmap.gain(float(q['lim_cov']))
    cands = planner.candidates(pose)
    t_setup = time.perf_counter() - t0
    chosen = (decision.cell[0], decision.cell[1], decision.heading)
    pilot = sample_candidates(cands, min(20, len(cands)), rng, chosen)
    t0 = time.perf_counter()
    planner.decide(gain, pose, pilot)
    per_cand = (time.perf_counter() - t0) / len(pilot)
    whole = kind == 'local' and per_cand * len(cands) <= cfg.baseline_budget
    if whole:
        t0 = time.perf_counter()
        best, best_util, rewards = planner.decide(gain, pose)
        t_base = time.perf_counter() - t0 + t_setup
        evaluated = len(cands)
        note = 'baseline run whole'
    else:
        sample_n = cfg.local_sample if kind == 'local' else cfg.map_sample
        sample = sample_candidates(cands, min(sample_n, len(cands)), rng, chosen)
        t0 = time.perf_counter()
        best, best_util, rewards = planner.decide(gain, pose, sample)
        per_cand = (time.perf_counter() - t0) / len(sample)
        t_base = t_setup + per_cand * len(cands)
        evaluated = len(sample)
        note = (f'baseline timed on {len(sample)} of {len(cands)} candidates (seeded sample '
                f'with the fast choice), decision time extrapolated')
    plain = {'ms': 1e3 * t_base, 'candidates': len(cands), 'evaluated': evaluated,
             'candidates_per_s': evaluated / max(t_base - t_setup, 1e-12) if whole
             else 1.0 / per_cand, 'seconds_per_candidate': (t_base - t_setup) / len(cands),
             'setup_ms': 1e3 * t_setup, 'whole': whole,
             'goal': list(best) if best is not None else None}
    agree = decision_agreement(ctrl, q, pose, decision, planner, gain, rewards, best, best_util,
                               whole, len(cands))
    return fast, plain, agree, note


def sample_candidates(cands, k, rng, must):
    """Return k candidates drawn without replacement (seeded), ``must`` among them if valid."""
    idx = rng.choice(len(cands), size=k, replace=False)
    out = [cands[i] for i in sorted(idx)]
    if must in cands and must not in out:
        out[-1] = must
    return out


def decision_agreement(ctrl, q, pose, decision, planner, gain, rewards, best, best_util, whole,
                       n_cands):
    """Compare every baseline-evaluated candidate's reward with the fast path's, and the goal."""
    fast_gain = ctrl.gain_for(0)
    window = ctrl.planner.window(np.asarray(pose))
    i0, j0 = window[0], window[1]
    fields = ctrl.planner.rewards(fast_gain, window)  # in the unit of reward_scale
    valid = ctrl.planner.valid_cells(np.asarray(pose), window)
    largest = float(np.max(np.abs(fields[:, valid]), initial=0.0)) if valid.any() else 0.0
    worst = 0.0
    for (i, j, h), rew in rewards.items():
        worst = max(worst, abs(fields[h, i - i0, j - j0] - rew))
    rel = worst / largest if largest > 0 else worst
    # the reward tolerance, plus the planner's tie tolerance (a fraction of the largest |util|)
    utils = [float(q['alpha']) * rew - planner.move_cost(pose, c)[0] for c, rew in rewards.items()]
    tol_util = AGREEMENT_TOL * (largest * float(q['alpha'])
                                + max([1.0] + [abs(u) for u in utils]))
    chosen = (decision.cell[0], decision.cell[1], decision.heading)
    same = best == chosen
    if chosen in rewards:
        util_chosen, _, _ = planner.utility(gain, pose, chosen)
        tied = util_chosen >= best_util - tol_util
    else:
        tied = False
    return {'max_reward_diff': worst, 'largest_reward': largest, 'relative_diff': rel,
            'rewards_agree': rel <= AGREEMENT_TOL, 'same_goal': bool(same),
            'goal_agrees': bool(same or tied), 'candidates_compared': len(rewards),
            'candidates_fast': int(decision.candidates), 'candidates_baseline': int(n_cands),
            'same_candidate_count': int(decision.candidates) == int(n_cands), 'whole': whole}
