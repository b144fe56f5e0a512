"""How training jobs are stacked and handed to workers (``make_groups``): every model in
exactly one stack of models that can share a forward, no split on one worker, and on two
workers the splits that shorten the estimated wall time (the paper zoo's 23 models: 79.9
-> 75.2 s estimated; 78.7 -> 74.5 s measured with `wmbench --jobs 2 train --zoo paper`).
The weights do not depend on the stacking (tests/learned/test_learned_train.py)."""

from wmbench.learned.train import Job, _group_key, estimated_cost, make_groups, makespan
from wmbench.learned.zoo import load_zoo


def _jobs(group="paper"):
    return [Job(e, f"{i:020x}", "a" * 20, "b" * 20)
            for i, e in enumerate(load_zoo().resolve(group))]


def _one_stack_per_kind(jobs):
    out: dict = {}
    for j in jobs:
        out.setdefault(_group_key(j), []).append(j)
    return sorted(out.values(), key=estimated_cost, reverse=True)


def test_each_model_once_in_a_compatible_stack():
    jobs = _jobs()
    for workers in (1, 2, 3, 8):
        groups = make_groups(jobs, workers)
        names = [j.name for g in groups for j in g]
        assert sorted(names) == sorted(j.name for j in jobs) and len(set(names)) == len(jobs)
        assert all(len({_group_key(j) for j in g}) == 1 for g in groups)
        costs = [estimated_cost(g) for g in groups]
        assert costs == sorted(costs, reverse=True)  # handed out largest first


def test_one_worker_keeps_whole_stacks():
    jobs = _jobs()
    assert [[j.name for j in g] for g in make_groups(jobs, 1)] == \
        [[j.name for j in g] for g in _one_stack_per_kind(jobs)]


def test_two_workers_split_only_what_shortens_the_wall_time():
    jobs = _jobs()
    whole = _one_stack_per_kind(jobs)
    groups = make_groups(jobs, 2)
    assert len(groups) > len(whole)  # the paper zoo gains from a split
    assert makespan(groups, 2) < 0.97 * makespan(whole, 2)
    # and no further single split would shorten it
    best = makespan(groups, 2)
    for i, g in enumerate(groups):
        for k in range(1, len(g) // 2 + 1):
            other = sorted([*groups[:i], g[:-k], g[-k:], *groups[i + 1:]],
                           key=estimated_cost, reverse=True)
            assert makespan(other, 2) >= best * (1 - 1e-3)
