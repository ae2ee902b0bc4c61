import itertools
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sponge.cli import main
from sponge.exceptions import InputError
from sponge.geometry.dishes import dish_from_source, make_dish, place_dish
from sponge.model.measured import MeasuredWhereKnown
from sponge.model.rigid import RigidFootprint
from sponge.perception.camera import capture
from sponge.perception.cloud_io import cloud_from_points, view_from_points
from sponge.plan import cover as cover_module
from sponge.plan.candidates import candidates_at, fits
from sponge.plan.cover import (check_reachable, cover_program, covered_by, greedy_cover, ilp_cover,
                               lp_relaxation, needed_points, random_covers, rounded_cover, searched_cover)
from sponge.plan.plan_file import cloud_from_record, plan_record, read_plan, write_json
from sponge.plan.planner import PlanSettings, plan_coverage
from sponge.plan.shorten import shorten_tour
from sponge.plan.strokes import StrokePredictor, prune_with_strokes
from sponge.plan.tour import order_twins, path_length, shortest_tour, two_opt, yaw_turn
from sponge.sim.frames import tool_rotation
from sponge.sim.press import PressSpec, start_height
from sponge.sim.scene import PressScene
from sponge.sim.slide import SurfaceGraph
from sponge.sim.sponge_body import SpongeSpec
from sponge.sim.validation import grid_cloud


def _matrix(sets, n):
    m = np.zeros((len(sets), n), dtype=bool)
    for row, members in enumerate(sets):
        m[row, list(members)] = True
    return m


# Greedy takes the 8-point set across both rows first and then needs two more; the optimum is the rows.
GREEDY_TRAP = _matrix([range(0, 7), range(7, 14), [0, 1, 2, 3, 7, 8, 9, 10], [4, 5, 11, 12], [6, 13]], 14)


def test_ilp_beats_greedy_on_a_known_instance_and_bounds_it():
    greedy = greedy_cover(GREEDY_TRAP)
    ilp = ilp_cover(GREEDY_TRAP)
    assert greedy.covered.all() and ilp.covered.all()
    assert len(ilp.rows) == 2 and sorted(ilp.rows) == [0, 1]
    assert len(greedy.rows) == 3
    assert ilp.lower_bound == 2 and ilp.optimal


def test_lp_bound_alone_matches_the_integer_programs_and_can_be_left_to_the_caller():
    # Three points, each pair a set: the LP takes every set at 1/2 (1.5, so 2); a partial
    # target of 2 points needs one set (LP 1).
    triangle = _matrix([[0, 1], [1, 2], [0, 2]], 3)
    assert lp_relaxation(triangle).bound == 2 and lp_relaxation(triangle, 2 / 3).bound == 1
    assert lp_relaxation(GREEDY_TRAP).bound == ilp_cover(GREEDY_TRAP).lower_bound == 2
    unbounded = ilp_cover(GREEDY_TRAP, lower_bound=False)  # the branch and bound's own proof
    assert sorted(unbounded.rows) == [0, 1] and unbounded.lower_bound in (None, 2)


def test_lp_bound_counts_a_press_stronger_than_the_need_as_the_need_and_stays_below_the_optimum():
    # Two points, one strong press each: unclipped, the LP would take a tenth of each (bound 1).
    strong = np.array([[10.0, 0.0], [0.0, 10.0]])
    assert lp_relaxation(strong).bound == 2 and ilp_cover(strong).optimal
    rng = np.random.default_rng(5)
    for _ in range(20):  # against every subset of 8 rows
        hits = rng.random((8, 12)) < 0.3
        matrix = np.where(hits, rng.uniform(0.2, 6.0, hits.shape), 0.0)
        matrix[0, ~covered_by(matrix, np.arange(8), 2.3)] = 2.3
        for target in (1.0, 0.75):
            needed = needed_points(target, 12)
            optimum = min(len(rows) for k in range(1, 9) for rows in itertools.combinations(range(8), k)
                          if covered_by(matrix, rows, 2.3).sum() >= needed)
            assert lp_relaxation(matrix, target, 2.3).bound <= optimum == len(ilp_cover(matrix, target, 1.0, 2.3).rows)


def test_rounding_the_lp_solution_finds_what_greedy_misses_and_keeps_no_redundant_press():
    relaxation = lp_relaxation(GREEDY_TRAP)
    assert relaxation.bound == 2 and np.allclose(relaxation.x, [1, 1, 0, 0, 0])
    assert sorted(rounded_cover(GREEDY_TRAP, relaxation).rows) == [0, 1]  # greedy: 3 presses
    rng = np.random.default_rng(3)
    hits = rng.random((60, 200)) < 0.08
    for target, need, matrix in [(1.0, 1.0, hits), (0.9, 1.0, hits),
                                 (1.0, 1.5, np.where(hits, rng.uniform(0.5, 2.0, hits.shape), 0.0))]:
        matrix = matrix.astype(float)
        matrix[0, ~covered_by(matrix, np.arange(60), need)] = need  # every point reachable
        rows = rounded_cover(matrix, lp_relaxation(matrix, target, need), target, need).rows
        needed = needed_points(target, 200)
        assert covered_by(matrix, rows, need).sum() >= needed
        assert len(set(rows.tolist())) == len(rows)
        for k in range(len(rows)):  # no press can go
            assert covered_by(matrix, np.delete(rows, k), need).sum() < needed
        assert len(ilp_cover(matrix, target, 0.0, need).rows) <= min(len(rows), len(greedy_cover(matrix, target, need).rows))


def test_cover_search_finds_the_cover_greedy_misses_and_never_returns_a_worse_one(monkeypatch):
    greedy = greedy_cover(GREEDY_TRAP).rows
    assert len(greedy) == 3
    # Recompleted by gain alone the trap's rows come back as greedy's; weighted by the LP's values
    # (which pick the two rows) the search finds the optimum.
    assert len(searched_cover(GREEDY_TRAP, greedy, steps=50)) == 3
    weight = lp_relaxation(GREEDY_TRAP).x + 1e-3
    assert sorted(searched_cover(GREEDY_TRAP, greedy, steps=50, weight=weight).tolist()) == [0, 1]
    assert np.array_equal(searched_cover(GREEDY_TRAP, [1, 0], weight=weight), [1, 0])  # optimal: as given
    steps = []  # at the LP's bound the search stops: nothing smaller exists
    completed = cover_module._completed
    monkeypatch.setattr(cover_module, "_completed", lambda *a, **k: steps.append(1) or completed(*a, **k))
    assert sorted(searched_cover(GREEDY_TRAP, greedy, steps=50, weight=weight, lower_bound=2).tolist()) == [0, 1]
    assert 1 <= len(steps) < 50
    steps.clear()
    assert searched_cover(GREEDY_TRAP, [1, 0], steps=50, lower_bound=2).tolist() == [1, 0] and not steps
    monkeypatch.undo()
    rng = np.random.default_rng(11)
    hits = rng.random((80, 300)) < 0.06
    strengths = np.where(hits, rng.uniform(0.3, 2.5, hits.shape), 0.0)
    for target, need, matrix in [(1.0, 1.0, hits.astype(float)), (0.9, 1.0, hits.astype(float)),
                                 (0.95, 1.5, strengths)]:
        matrix[0, ~covered_by(matrix, np.arange(80), need)] = need  # every point reachable
        needed = needed_points(target, 300)
        start = greedy_cover(matrix, target, need).rows
        found = searched_cover(matrix, start, target, need, steps=200, seed=4)
        assert covered_by(matrix, found, need).sum() >= needed
        assert len(set(found.tolist())) == len(found) <= len(start)
        assert np.array_equal(found, searched_cover(matrix, start, target, need, steps=200, seed=4))  # seeded
    assert len(found) < len(start)  # the strengths' greedy cover has slack the search finds


def _sparse_strengths(rng, shape, density):
    hits = rng.random(shape) < density
    return np.where(hits, rng.uniform(0.05, 3.0, shape), 0.0)


def test_greedy_takes_the_largest_gain_recomputed_from_scratch_at_every_step():
    # The greedy cover updates its gains only where a press changed the points' deficits; recomputed
    # over the whole matrix each step they pick the same rows (ties: the first row), 0/1 or strengths.
    rng = np.random.default_rng(5)
    bools = (rng.random((80, 300)) < 0.06).astype(float)
    bools[np.arange(4), :] = bools[4]  # rows that tie exactly
    strengths = _sparse_strengths(rng, (80, 300), 0.06)
    for matrix, need, target in [(bools, 1.0, 0.9), (strengths, 2.0, 0.8), (strengths, 0.5, 0.95)]:
        needed = check_reachable(matrix, target, need)
        rows, have = [], np.zeros(matrix.shape[1])
        while (have >= need - 1e-9).sum() < needed:
            gains = np.minimum(matrix, np.maximum(need - have, 0.0)).sum(axis=1)
            gains[rows] = -1.0
            rows.append(int(np.flatnonzero(gains >= gains.max() - 1e-9)[0]))
            have += matrix[rows[-1]]
        assert greedy_cover(matrix, target, need).rows.tolist() == rows


def test_points_covered_by_the_same_candidates_share_one_constraint_in_the_order_of_their_columns():
    rng = np.random.default_rng(6)
    matrix = _sparse_strengths(rng, (30, 120), 0.15)
    matrix[:, 60:] = matrix[:, rng.integers(0, 60, 60)]  # half the points repeat another's column
    matrix[:5, 100:110] = 0.0  # and some differ from theirs only in the first rows
    matrix[:, 110:] = 0.0  # and ten points no candidate reaches
    program = cover_program(matrix, 0.8)
    links, total = program["constraints"]
    in_reach = np.minimum(matrix[:, covered_by(matrix, np.arange(30))], 1.0)  # clipped at the need
    patterns, counts = np.unique(in_reach.T, axis=0, return_counts=True)  # lexicographic
    assert 60 <= len(patterns) < 110
    assert np.array_equal(links.A.toarray()[:, :30], patterns)
    assert np.array_equal(total.A.toarray()[0, 30:], counts)
    assert np.array_equal(links.A.toarray()[:, 30:], -np.eye(len(patterns)))


def test_partial_target_and_unreachable_target():
    sets = _matrix([range(0, 10), range(10, 19)], 20)  # point 19 is in no set
    with pytest.raises(InputError, match="best reachable is 0.9500"):
        greedy_cover(sets, 1.0)
    assert len(ilp_cover(sets, 0.5).rows) == 1
    cover = ilp_cover(sets, None)  # every reachable point
    assert cover.covered.sum() == 19 and len(cover.rows) == 2


def test_out_of_reach_target_stops_or_falls_back_to_max_or_its_share_of_the_reachable():
    sets = _matrix([range(0, 50), range(50, 80)], 100)  # 80 of 100 points reachable
    with pytest.raises(InputError, match=r"best reachable is 0.8000.*--out-of-reach scale \(90% of the reachable points\)"):
        check_reachable(sets, 0.9)
    assert check_reachable(sets, 0.9, out_of_reach="max") == 80
    assert check_reachable(sets, 0.9, out_of_reach="scale") == 72  # 0.9 of the 80
    assert check_reachable(sets, 0.5, out_of_reach="scale") == 50  # in reach: the target as asked
    with pytest.raises(InputError, match="unknown --out-of-reach"):
        check_reachable(sets, 0.9, out_of_reach="most")


def test_two_opt_and_shortest_tour_find_the_straight_line():
    rng = np.random.default_rng(0)
    line = np.c_[np.linspace(0, 1, 12), np.zeros(12), np.zeros(12)]
    shuffled = line[rng.permutation(12)]
    for order in (two_opt(shuffled), shortest_tour(shuffled)):
        assert sorted(order) == list(range(12))
        assert path_length(shuffled, order) == pytest.approx(1.0)
    start = np.array([1.2, 0, 0])  # begin at the far end
    order = shortest_tour(shuffled, start)
    assert shuffled[order[0], 0] == pytest.approx(1.0)
    assert path_length(shuffled, order, start) == pytest.approx(1.2)


def test_shortest_tour_is_the_optimal_open_path_on_small_sets():
    # Every order of 8 presses, with and without a start: the tour must be the shortest open path.
    import itertools
    rng = np.random.default_rng(3)
    orders = np.array(list(itertools.permutations(range(8))))
    for trial in range(6):
        positions = rng.uniform(0, 0.3, (8, 3))
        start = None if trial % 2 else rng.uniform(0, 0.3, 3)
        steps = np.linalg.norm(np.diff(positions[orders], axis=1), axis=2).sum(axis=1)
        best = (steps if start is None else steps + np.linalg.norm(positions[orders[:, 0]] - start, axis=1)).min()
        order = shortest_tour(positions, start)
        assert sorted(order) == list(range(8))
        assert path_length(positions, order, start) == pytest.approx(best, rel=1e-6)


def test_shortest_tour_beats_two_opt_on_a_larger_set():
    rng = np.random.default_rng(4)
    positions, start = rng.uniform(0, 0.3, (60, 3)), np.zeros(3)
    order = shortest_tour(positions, start)
    assert sorted(order) == list(range(60))
    assert path_length(positions, order, start) < path_length(positions, two_opt(positions, start), start)


def test_shortest_tour_is_the_same_every_time_twins_included():
    # Its search picks either way round at random, and presses at one point (zero apart) in any
    # order; a plan must not (sliding covers differently, and shortening walks the tour in order).
    def twins_in_order(positions, order):
        twins = np.flatnonzero(np.all(positions[order[1:]] == positions[order[:-1]], axis=1))
        return len(twins) == len(positions) - len(np.unique(positions, axis=0)) and np.all(order[twins] < order[twins + 1])

    rng = np.random.default_rng(5)
    # 18 presses: fast-tsp's exact search, so the same tour every call whatever the machine's load.
    small = rng.uniform(0, 0.3, (14, 3))
    small = np.vstack([small, small[:4]])
    for start in (None, np.zeros(3)):
        orders = {tuple(shortest_tour(small, start)) for _ in range(8)}
        assert len(orders) == 1 and twins_in_order(small, np.array(orders.pop()))
    # 80 presses: a time-limited local search, whose tour a loaded machine may change; the twins still
    # come next to each other by index, and without a start the path runs from its lower-index end.
    positions = rng.uniform(0, 0.3, (60, 3))
    positions = np.vstack([positions, positions[:20]])
    for start in (None, np.zeros(3)):
        for _ in range(4):
            order = shortest_tour(positions, start)
            assert sorted(order) == list(range(80)) and twins_in_order(positions, order)
            if start is None:
                last_run = np.flatnonzero(np.any(positions[order[1:]] != positions[order[:-1]], axis=1))[-1] + 1
                assert order[0] < order[last_run]


def _turning(yaws) -> float:
    return float(yaw_turn(yaws[:-1], yaws[1:]).sum())


def test_presses_at_one_point_are_ordered_to_turn_least_whatever_order_they_came_in():
    rng = np.random.default_rng(2)
    yaw_set = np.radians([-45.0, 0.0, 45.0, 90.0])
    for _ in range(20):
        points = rng.choice(6, size=5, replace=False)
        indices = np.repeat(points, rng.integers(1, 4, size=5))  # runs of one to three twins
        yaws = np.concatenate([rng.choice(yaw_set, size=(indices == p).sum(), replace=False) for p in points])
        order = order_twins(indices, yaws)
        assert np.array_equal(indices[order], indices)  # the points' order stays
        runs = np.split(np.arange(len(indices)), np.flatnonzero(np.diff(indices)) + 1)
        best = min(_turning(yaws[np.concatenate(p)])
                   for p in itertools.product(*[itertools.permutations(run) for run in runs]))
        assert _turning(yaws[order]) == pytest.approx(best)
        # Twins shuffled within their runs come back in the same order.
        shuffled = np.concatenate([rng.permutation(run) for run in runs])
        assert np.array_equal(yaws[shuffled][order_twins(indices, yaws[shuffled])], yaws[order])


def test_candidates_keep_exactly_the_presses_that_fit():
    cloud = capture(make_dish("pan"), 1024)  # a pan's wall leaves no room for some presses
    centres = np.arange(0, 1024, 16)
    candidates = candidates_at(cloud, centres, (-45.0, 0.0, 45.0, 90.0))
    expected = [(i, np.radians(y)) for i in centres for y in (-45.0, 0.0, 45.0, 90.0)
                if fits(cloud, int(i), np.radians(y))]
    assert 0 < len(expected) < 4 * len(centres)
    assert candidates.indices.tolist() == [i for i, _ in expected]
    assert candidates.yaws == pytest.approx([y for _, y in expected])


def test_shorten_drops_a_redundant_press_and_swaps_a_far_one_for_its_near_twin():
    # Ten points on a line; A and its far twin C cover 0-4, B covers 5-9, D covers 3-6.
    cover = np.zeros((4, 10))
    cover[0, :5] = cover[2, :5] = cover[1, 5:] = cover[3, 3:7] = 1
    positions = np.array([[0.2, 0, 0], [0.7, 0, 0], [5.0, 5.0, 0], [0.45, 0, 0]])
    rows = shorten_tour(cover, [2, 1, 3], positions, needed=10)
    assert sorted(rows) == [0, 1]
    assert path_length(positions, rows) == pytest.approx(0.5)


def test_shorten_keeps_the_target_and_never_lengthens_the_tour():
    rng = np.random.default_rng(1)
    points, positions = rng.uniform(0, 1, (400, 3)), rng.uniform(0, 1, (150, 3))
    points[:, 2] = positions[:, 2] = 0
    strength = (np.linalg.norm(positions[:, None] - points[None], axis=2) < 0.2).astype(float)
    rows = greedy_cover(strength, 0.95).rows
    needed = int(np.ceil(0.95 * 400))
    start = np.array([0.0, 0.0, 0.0])
    short = shorten_tour(strength, rows, positions, needed, start=start)
    assert len(short) <= len(rows) and len(set(short)) == len(short)
    assert covered_by(strength, short).sum() >= needed
    before = path_length(positions, rows[shortest_tour(positions[rows], start)], start)
    assert path_length(positions, short, start) < before


@pytest.fixture(scope="module")
def plate_cloud():
    return capture(make_dish("plate"), 1024)


def test_cloud_fit_test_agrees_with_the_physics_start_test():
    dish = make_dish("square")
    cloud = capture(dish, 2048)
    scene = PressScene(dish, SpongeSpec())
    rng = np.random.default_rng(3)
    agree, blocked = 0, 0
    for index, yaw in zip(rng.integers(0, len(cloud), 60), rng.uniform(-np.pi / 2, np.pi / 2, 60)):
        rotation = tool_rotation(cloud.normals[index], yaw).T
        physics = start_height(scene, rotation, -rotation @ cloud.points[index], PressSpec()) is not None
        agree += physics == fits(cloud, index, yaw)
        blocked += not physics
    assert blocked >= 5  # the square dish's steep walls block some presses
    assert agree >= 54


def test_plans_cover_the_target_and_ilp_needs_no_more_presses_than_greedy(plate_cloud):
    model = RigidFootprint()
    plans = {p: plan_coverage(plate_cloud, model, PlanSettings(planner=p, centres=64, target=0.97, n_sets=8))
             for p in ("greedy", "ilp", "paper")}
    for plan in plans.values():
        assert plan.coverage >= 0.97
        # The stored maps are the model's maps of the chosen presses, in visiting order.
        assert np.array_equal(plan.maps, model.predict_maps(plate_cloud, plan.indices, plan.yaws))
        assert np.array_equal(plan.counts, plan.maps.sum(axis=0))
        assert plan.path_length == pytest.approx(path_length(plate_cloud.points, plan.indices))
    assert len(plans["ilp"]) <= len(plans["greedy"])
    # Both set-cover planners report the LP bound (solved beside the cover), the paper planner none.
    assert 1 <= plans["greedy"].lower_bound <= plans["ilp"].lower_bound <= len(plans["ilp"])
    assert plans["paper"].lower_bound is None


def test_cover_search_plans_no_more_presses_and_keeps_the_target(plate_cloud):
    model = RigidFootprint()
    plain, searched = (plan_coverage(plate_cloud, model, PlanSettings(centres=64, target=0.97, cover_search=steps))
                       for steps in (0, 100))
    assert searched.coverage >= 0.97 and len(searched) <= len(plain)
    assert searched.lower_bound == plain.lower_bound <= len(searched)


def test_paper_planner_keeps_its_smallest_random_cover():
    # Point k of a line is covered by presses at k-1, k, k+1: every cover needs at least n/3 presses.
    n = 30

    def predict(indices, yaws):
        maps = np.zeros((len(indices), n), dtype=bool)
        for row, i in enumerate(indices):
            maps[row, max(0, i - 1): i + 2] = True
        return maps

    presses, maps, predicted = random_covers(predict, lambda i, y: True, n, 1.0, n_sets=20, seed=1)
    covered = maps.any(axis=0)
    assert np.array_equal(maps, predict(np.array([p[0] for p in presses]), None))
    one, _, _ = random_covers(predict, lambda i, y: True, n, 1.0, n_sets=1, seed=1)
    assert predicted >= 20 * n // 3
    assert covered.all()
    assert n // 3 <= len(presses) <= len(one)


def test_plan_file_round_trip(tmp_path, plate_cloud):
    plan = plan_coverage(plate_cloud, RigidFootprint(), PlanSettings(planner="greedy", centres=32, target=0.9))
    record = plan_record(plan, plate_cloud, dish={"name": "plate", "source": {"family": "plate"}},
                         model={"name": "rigid", "path": "rigid"}, sponge={}, press=PressSpec().to_dict(),
                         approach_offset=0.04)
    write_json(tmp_path / "plan.json", record)
    back = read_plan(tmp_path / "plan.json")
    cloud = cloud_from_record(back)
    assert np.allclose(cloud.points, plate_cloud.points, atol=1e-6)
    assert back["summary"]["waypoints"] == len(plan) == len(back["waypoints"])
    for wp, index, yaw in zip(back["waypoints"], plan.indices, plan.yaws):
        rotation = Rotation.from_quat(wp["tool_quaternion"]).as_matrix()
        assert np.allclose(rotation, tool_rotation(plate_cloud.normals[index], yaw), atol=1e-6)
        assert np.allclose(wp["approach_position"], np.add(wp["position"], 0.04 * np.asarray(wp["normal"])), atol=2e-6)
        assert wp["press_force_n"] == 5.0


def test_placed_dish_is_rebuilt_from_its_source():
    placed = place_dish(make_dish("pan"), 30.0, [0.1, -0.2, 0.05])
    rebuilt = dish_from_source(json.loads(json.dumps(placed.source)))
    assert np.allclose(rebuilt.mesh.vertices, placed.mesh.vertices)
    c, s = np.cos(np.radians(30.0)), np.sin(np.radians(30.0))
    turned = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ make_dish("pan").mesh.centroid
    assert np.allclose(placed.mesh.centroid, turned + [0.1, -0.2, 0.05])
    assert len(rebuilt.convex_parts) == len(placed.convex_parts)


def test_cloud_from_points_estimates_area_per_point(plate_cloud):
    again = cloud_from_points(plate_cloud.points)
    assert again.point_area == pytest.approx(plate_cloud.point_area, rel=0.25)
    assert np.all(np.sum(again.normals * plate_cloud.normals, axis=1) > 0.9)
    # Thinned from one view: the clouds ``cloud_from_points`` makes, the area measured on each.
    view = view_from_points(plate_cloud.points)
    thinned = view.cloud(1000)
    assert np.array_equal(thinned.points, cloud_from_points(plate_cloud.points, n_points=1000).points)
    assert np.array_equal(view.cloud(4096).points, again.points)  # no more points than the view has
    assert thinned.point_area * 1000 == pytest.approx(again.point_area * len(again), rel=0.05)


def run(*args):
    return subprocess.run([sys.executable, "-m", "sponge.cli", *args], capture_output=True, text=True, timeout=300)


def test_plan_cli_writes_plan_picture_and_view(tmp_path):
    out = tmp_path / "plan"
    done = run("plan", "--dish", "plate", "--model", "rigid", "--planner", "ilp", "--target", "0.98",
               "--centres", "48", "--points", "1024", "--start", "0,0,0.2", "--out", str(out), "--json")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    for key in ("waypoints", "predicted_coverage", "path_length_m", "lower_bound", "plan_time_s"):
        assert key in summary
    assert summary["predicted_coverage"] >= 0.98
    assert summary["lower_bound"] <= summary["waypoints"]
    record = read_plan(out / "plan.json")
    assert record["dish"]["source"]["family"] == "plate" and record["start"] == [0, 0, 0.2]
    assert (out / "plan.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    html = (out / "plan.html").read_text()
    assert "plotly" in html and len(html) > 1_000_000  # carries its own script: works offline


def test_strokes_make_the_presses_between_two_ends_of_a_straight_line_redundant():
    cloud = grid_cloud(0.0, step=0.004, half=0.16)
    model = RigidFootprint()
    # Footprints 11.2 cm long, 12 cm apart: no overlap.
    line = [int(np.argmin(np.linalg.norm(cloud.points - [x, 0, 0], axis=1))) for x in (-0.12, 0, 0.12)]
    yaws = np.zeros(len(line))
    presses = model.predict(cloud, line, yaws)

    def probabilities(indices, yaws):
        return model.predict(cloud, indices, yaws)

    def at_threshold(probs):
        return (probs >= model.threshold).astype(float)

    strokes = StrokePredictor(cloud, probabilities, at_threshold)
    sweep = strokes(line[0], 0.0, line[1], 0.0)
    assert sweep.any() and not (sweep > 0)[np.abs(cloud.points[:, 1]) > 0.04].any()  # a band the sponge wide
    coarse = StrokePredictor(cloud, probabilities, at_threshold, spacing=0.04)
    coarse_sweep = coarse(line[0], 0.0, line[1], 0.0)
    assert 0 < coarse.maps < strokes.maps  # fewer presses predicted along the same course
    assert coarse_sweep.sum() < sweep.sum() and np.all(sweep[coarse_sweep > 0] > 0)  # the rigid band, less of it
    kept, total = prune_with_strokes(np.array(line), yaws, presses, strokes, 1.0, None)
    assert list(kept) == [0, 2]  # the stroke from end to end wipes the footprint between
    before = presses.sum(axis=0) + sum(strokes(a, 0.0, b, 0.0) for a, b in zip(line[:-1], line[1:]))
    assert np.all(total[before >= 1] >= 1)  # nothing covered before is lost
    # Where a stroke alone cannot cover a point (it is trusted at 0.75, the cover needs 0.9), nothing goes.
    doubtful = StrokePredictor(cloud, probabilities, lambda p: -np.log1p(-np.minimum(p, 0.999)))
    kept, _ = prune_with_strokes(np.array(line), yaws, -np.log1p(-np.minimum(presses, 0.999)), doubtful,
                                 -np.log1p(-0.9), None)
    assert len(kept) == len(line)
    trusted = StrokePredictor(cloud, probabilities, lambda p: -np.log1p(-np.minimum(p, 0.999)), trust=1.0)
    kept, _ = prune_with_strokes(np.array(line), yaws, -np.log1p(-np.minimum(presses, 0.999)), trusted,
                                 -np.log1p(-0.9), None)
    assert list(kept) == [0, 2]  # trusted fully, the stroke alone covers what the middle press did


def test_surface_paths_are_short_even_and_the_same_from_the_cache():
    cloud = grid_cloud(0.0, step=0.004, half=0.06)
    graph = SurfaceGraph(cloud)
    start, end = (int(np.argmin(np.linalg.norm(cloud.points - p, axis=1)))
                  for p in ([-0.05, -0.02, 0], [0.05, 0.03, 0]))
    points, normals = graph.path(start, end, 0.005)
    assert np.allclose(points[[0, -1]], cloud.points[[start, end]]) and np.allclose(normals, [0, 0, 1])
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    assert steps.max() <= 0.005 + 1e-12 and steps.min() > 0.004  # even along the way (chords of its bends)
    straight = np.linalg.norm(cloud.points[end] - cloud.points[start])
    assert straight <= steps.sum() <= 1.09 * straight  # 8 neighbours on a grid: at most 8% longer
    again, back = graph.path(start, end, 0.005), SurfaceGraph(cloud).path(end, start, 0.005)
    assert np.array_equal(again[0], points) and np.array_equal(again[1], normals)
    assert np.isclose(np.linalg.norm(np.diff(back[0], axis=0), axis=1).sum(), steps.sum())


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--dish", "bowl", "--planner", "magic"], "unknown --planner"),
        (["--dish", "bowl", "--target", "1.5"], "--target"),
        (["--dish", "bowl", "--model", "nowhere"], "not a model folder"),
        (["--dish", "bowl", "--cloud", "x.npy"], "exactly one"),
        (["--cloud", "missing.npy"], "does not exist"),
        (["--dish", "bowl", "--crop", "0,0,0,1,1,1"], "describe a --cloud"),
        (["--cloud", "x.npy", "--place", "0,0,0,0"], "--place moves a --dish"),
        (["--dish", "bowl", "--planner", "paper", "--strokes"], "--strokes needs"),
        (["--dish", "bowl", "--time-limit", "-1"], "--time-limit must be zero or positive"),
        (["--dish", "bowl", "--time-limit", "nan"], "--time-limit"),
        (["--dish", "bowl", "--strokes", "--stroke-spacing", "0"], "--stroke-spacing must be"),
        (["--dish", "bowl", "--strokes", "--stroke-spacing", "nan"], "--stroke-spacing must be"),
        (["--dish", "bowl", "--strokes", "--stroke-trust", "1.5"], "--stroke-trust must be"),
        (["--dish", "bowl", "--strokes", "--stroke-trust", "nan"], "--stroke-trust must be"),
        (["--dish", "bowl", "--cover-search", "-1"], "--cover-search must be"),
        (["--dish", "bowl", "--cover-search", "many"], "--cover-search"),
        (["--dish", "bowl", "--yaws=0,ninety"], "--yaws (degrees) must be one or more finite"),
        (["--dish", "bowl", "--yaws=0,inf"], "--yaws (degrees) must be one or more finite"),
    ],
)
def test_plan_bad_input_is_one_line_and_exit_2(capsys, tmp_path, args, needle):
    code = main(["plan", *args, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_plan_refuses_bad_clouds(capsys, tmp_path):
    rng = np.random.default_rng(0)
    cases = {
        "empty.npy": np.zeros((0, 3)),
        "nan.npy": np.r_[rng.uniform(-0.1, 0.1, (500, 3)), [[np.nan, 0, 0]]],
        "sparse.npy": np.c_[rng.uniform(-0.4, 0.4, (100, 2)), np.zeros(100)],
        "shape.npy": np.zeros((100, 4)),
        "line.npy": np.c_[np.linspace(0, 0.1, 200), np.zeros(200), np.zeros(200)],
    }
    for name, array in cases.items():
        np.save(tmp_path / name, array)
        code = main(["plan", "--cloud", str(tmp_path / name), "--segmented", "--out", str(tmp_path / "o"),
                     "--model", "rigid"])
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1, (name, err)
    assert not (tmp_path / "o").exists()


def test_a_sparse_cloud_without_normals_is_planned_with_a_warning(capsys, tmp_path, bowl):
    from sponge.perception.camera import look

    view = look(bowl)
    sparse = view.cloud(4096)
    np.save(tmp_path / "points.npy", sparse.points)
    np.save(tmp_path / "with_normals.npy", np.c_[sparse.points, sparse.normals])
    np.save(tmp_path / "dense.npy", view.points)
    for name, warned in (("points.npy", True), ("with_normals.npy", False), ("dense.npy", False)):
        out = tmp_path / name.replace(".npy", "")
        code = main(["plan", "--cloud", str(tmp_path / name), "--segmented", "--model", "rigid", "--planner", "greedy",
                     "--centres", "16", "--target", "0.3", "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 0 and ("the cloud has no normals" in err) == warned, (name, err)
        source = json.loads((out / "plan.json").read_text())["dish"]["source"]
        assert source["normals"] == ("from the file" if name == "with_normals.npy" else "estimated")
        assert source["smoothing"] == {"points.npy": "none (too sparse: the 30 nearest reach 8.7 mm)",
                                       "with_normals.npy": "none (the file's normals are used)",
                                       "dense.npy": "local quadrics of 30 neighbours"}[name]


def test_corrupt_cloud_files_are_one_line_errors_without_the_readers_chatter(capfd, tmp_path):
    # Open3D's PLY reader prints its parse errors from C (past Python's sys.stderr) and hands back
    # what it read before them: a truncated file must not pass for a cloud of its first points.
    header = "ply\nformat ascii 1.0\nelement vertex 100\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    rows = "".join(f"{0.001 * i} {0.002 * i} 0\n" for i in range(99)) + "0.1 0.1"  # one value short
    files = {"garbage.ply": "not a cloud\n", "truncated.ply": header + rows, "text.pcd": "# not a point cloud\n"}
    for name, text in files.items():
        (tmp_path / name).write_text(text)
        code = main(["plan", "--cloud", str(tmp_path / name), "--segmented", "--out", str(tmp_path / "o"),
                     "--model", "rigid"])
        out, err = capfd.readouterr()
        assert code == 2 and not out.strip(), (name, out)
        assert len(err.strip().splitlines()) == 1 and "could not read cloud" in err, (name, err)
    (tmp_path / "whole.ply").write_text(header + rows + " 0\n")  # the same file, complete, reads
    from sponge.perception.cloud_io import _c_stderr_captured, read_points

    points, normals = read_points(tmp_path / "whole.ply")
    assert points.shape == (100, 3) and normals is None and not capfd.readouterr().err.strip()
    assert not (tmp_path / "o").exists()
    with _c_stderr_captured() as messages:  # what C writes to the descriptor meanwhile, and only then
        os.write(2, b"from C\n")
    os.write(2, b"after\n")
    assert messages() == ["from C"] and capfd.readouterr().err == "after\n"


def test_unreachable_target_names_the_best_reachable(capsys, tmp_path):
    # The soft sponge bridges the plate's crease between floor and rim: no press touches some of it.
    code = main(["plan", "--dish", "plate", "--centres", "48", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "best reachable" in err and "--target max" in err
    assert not (tmp_path / "o").exists()


def test_scaled_target_plans_its_share_of_the_reachable_points_with_no_more_presses(plate_cloud):
    class HalfBlind(RigidFootprint):  # never predicts contact on the far side of the plate: out of reach
        def predict(self, cloud, indices, yaws):
            return super().predict(cloud, indices, yaws) * (cloud.points[:, 0] < 0.05)

    model = HalfBlind()
    full = plan_coverage(plate_cloud, model, PlanSettings(planner="greedy", target=1.0, centres=48,
                                                          out_of_reach="max"))
    scaled = plan_coverage(plate_cloud, model, PlanSettings(planner="greedy", target=0.9, centres=48,
                                                            out_of_reach="scale"))
    reachable = len(plate_cloud) - len(full.unreachable)
    assert reachable < 0.9 * len(plate_cloud)
    assert full.target_used is None and full.covered.sum() == reachable
    assert scaled.target_used == pytest.approx(np.ceil(0.9 * reachable) / len(plate_cloud))
    assert scaled.covered.sum() >= 0.9 * reachable and len(scaled) <= len(full)


def test_confident_cover_presses_uncertain_points_twice():
    # Points 0-2 are touched with probability 0.6 by each of two presses, points 3-5 with 0.95 by one.
    probs = np.array([[0.6, 0.6, 0.6, 0.0, 0.0, 0.0],
                      [0.6, 0.6, 0.6, 0.0, 0.0, 0.0],
                      [0.0, 0.0, 0.0, 0.95, 0.95, 0.95]])
    strength = -np.log1p(-probs)
    need = -np.log1p(-0.8)  # each point touched with probability >= 0.8: 1 - 0.4^2 = 0.84 will do
    for cover in (greedy_cover(strength, 1.0, need), ilp_cover(strength, 1.0, need=need)):
        assert sorted(cover.rows) == [0, 1, 2] and cover.covered.all()
    with pytest.raises(InputError, match="best reachable is 0.5000"):
        greedy_cover(strength, 1.0, -np.log1p(-0.9))  # 0.84 < 0.9: points 0-2 out of reach


@pytest.mark.parametrize("planner", ["ilp", "paper"])
def test_points_already_clean_get_no_presses_and_count_toward_the_target(plate_cloud, planner):
    settings = PlanSettings(planner=planner, centres=48, target=0.9, n_sets=4)
    model = RigidFootprint()
    full = plan_coverage(plate_cloud, model, settings)
    clean = plate_cloud.points[:, 0] > 0  # one half seen clean after an earlier pass
    rest = plan_coverage(plate_cloud, model, settings, clean=clean)
    assert len(rest) < len(full) and rest.coverage >= 0.9 and rest.covered[clean].all()
    # Every press is for the dirty half: each touches some of it.
    assert all((contact & ~clean).any() for contact in rest.maps)
    assert plan_coverage(plate_cloud, model, settings, clean=np.ones(len(plate_cloud), bool)).indices.size == 0
    with pytest.raises(InputError, match="bool mask"):
        plan_coverage(plate_cloud, model, settings, clean=clean[:10])


def test_presses_already_made_are_known_by_what_they_touched(plate_cloud):
    settings = PlanSettings(planner="greedy", centres=48, target=0.9)
    model = RigidFootprint()
    first = plan_coverage(plate_cloud, model, settings)
    made = first.indices[:5], first.yaws[:5] + np.pi, np.zeros((5, len(plate_cloud)), bool)  # a half turn: same press
    made[2][0, :3] = True
    known = MeasuredWhereKnown(model, *made)
    probs = known.predict(plate_cloud, first.indices, first.yaws)
    assert (probs[:5] == made[2]).all()
    assert np.allclose(probs[5:], model.predict(plate_cloud, first.indices[5:], first.yaws[5:]))
    # Five presses that touched nothing: the next plan does not offer them again.
    again = plan_coverage(plate_cloud, known, settings)
    pairs = {(int(i), round(float(y), 6)) for i, y in zip(again.indices, again.yaws)}
    assert not pairs & {(int(i), round(float(y), 6)) for i, y in zip(first.indices[:5], first.yaws[:5])}
    assert again.coverage >= 0.9


def test_replan_covers_what_a_mask_leaves_dirty_and_refuses_bad_masks(capsys, tmp_path):
    first = tmp_path / "first"
    assert main(["plan", "--dish", "plate", "--points", "1024", "--centres", "32", "--model", "rigid",
                 "--planner", "greedy", "--target", "0.9", "--out", str(first), "--json"]) == 0
    planned = json.loads(capsys.readouterr().out)
    record = read_plan(first / "plan.json")
    seen = sorted({i for w in record["waypoints"][:4] for i in w["predicted_points"]})  # wiped: 4 presses
    np.save(tmp_path / "clean.npy", np.array(seen))
    again = tmp_path / "again"
    assert main(["replan", "--plan", str(first / "plan.json"), "--clean", str(tmp_path / "clean.npy"),
                 "--out", str(again), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    new = read_plan(again / "plan.json")
    assert 0 < summary["waypoints"] < planned["waypoints"] and summary["predicted_coverage"] >= 0.9
    assert new["replanned_from"]["clean_points"] == len(seen) and new["start"] == record["waypoints"][-1]["position"]
    assert new["cloud"] == record["cloud"] and (again / "plan.png").stat().st_size > 0
    mask = np.zeros(1024, bool)
    mask[seen] = True
    for points in (mask[:100], np.array([5, 2000])):
        np.save(tmp_path / "bad.npy", points)
        assert main(["replan", "--plan", str(first / "plan.json"), "--clean", str(tmp_path / "bad.npy"),
                     "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err
        assert "--clean" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()
    assert main(["replan", "--plan", str(first / "plan.json"), "--clean", str(tmp_path / "clean.npy"),
                 "--out", str(first)]) == 2  # would overwrite the plan it replans
