import numpy as np
import pytest

from sponge.check.execute import execute
from sponge.check.repair import Repairer, _cheapest_insertions
from sponge.geometry.dishes import make_dish
from sponge.model.base import ContactModel
from sponge.model.measured import press_key
from sponge.model.rigid import RigidFootprint
from sponge.perception.camera import capture
from sponge.plan.planner import PlanSettings, plan_coverage


@pytest.fixture(scope="module")
def plate_cloud():
    return capture(make_dish("plate"), 1024)


def _failed_press(plan):
    """The plan's press with the most points no other press is predicted to touch."""
    others = [np.delete(plan.maps, k, axis=0).any(axis=0) for k in range(len(plan))]
    return int(np.argmax([(plan.maps[k] & ~others[k]).sum() for k in range(len(plan))]))


def test_a_press_that_touched_nothing_is_made_good_next_to_it_and_not_forever(plate_cloud):
    model = RigidFootprint()
    plan = plan_coverage(plate_cloud, model, PlanSettings(planner="greedy", centres=48, target=0.9))
    k = _failed_press(plan)
    remaining = [(int(i), float(y)) for i, y in zip(np.delete(plan.indices, k), np.delete(plan.yaws, k))]
    orphans = plan.maps[k] & ~np.delete(plan.maps, k, axis=0).any(axis=0)
    assert orphans.sum() >= 3
    repair = Repairer(plate_cloud, model, plan.indices, plan.yaws)
    nothing = np.zeros((1, len(plate_cloud)), bool)
    made = (plan.indices[[k]], plan.yaws[[k]], nothing)
    # Cleaned all it was meant to: nothing to repair.
    assert repair(made, plan.maps[k].copy(), remaining) == []
    presses = repair(made, np.zeros(len(plate_cloud), bool), remaining)
    assert 1 <= len(presses) <= repair.per_press
    for _, index, yaw in presses:
        assert orphans[index]  # centred on a point the failed press left
        predicted = model.predict_maps(plate_cloud, [index], [yaw])[0]
        assert (predicted & orphans).sum() >= repair.min_points
    # Presses that touch nothing either: each missed point is aimed at a bounded number of times.
    rounds = 0
    while presses:
        rounds += 1
        made = tuple(np.concatenate([a, b]) for a, b in
                     zip(made, (np.array([p[1] for p in presses]), np.array([p[2] for p in presses]),
                                np.zeros((len(presses), len(plate_cloud)), bool))))
        presses = repair(made, np.zeros(len(plate_cloud), bool), remaining)
        # A press known to have touched nothing is not offered again.
        assert not {press_key(p[1], p[2]) for p in presses} & {press_key(i, y) for i, y in zip(*made[:2])}
        assert rounds < 20
    assert repair.added <= repair.attempts * orphans.sum()


def test_added_presses_go_where_they_lengthen_the_way_least():
    points = np.array([[x, 0.0, 0.0] for x in (0.0, 0.1, 0.2, 0.3, 0.4, 0.05)])
    # From point 0 through 2 and 3: point 1 fits between 0 and 2, point 4 after 3, point 5 before 1.
    assert _cheapest_insertions(points, 0, [2, 3], [(1, 0.5), (4, 0.0), (5, 0.1)]) == [
        (0, 5, 0.1), (0, 1, 0.5), (2, 4, 0.0)]


class _Optimist(ContactModel):
    """Predicts that a press touches every point within 6 cm: far more than the sponge reaches."""

    name = "optimist"

    def predict(self, cloud, indices, yaws):
        return (np.linalg.norm(cloud.points[None] - cloud.points[np.asarray(indices)][:, None], axis=2) < 0.06) * 1.0


@pytest.mark.slow
def test_repair_presses_where_an_overconfident_plan_missed(plate_cloud):
    dish, model = make_dish("plate"), _Optimist()
    plan = plan_coverage(plate_cloud, model, PlanSettings(planner="greedy", centres=48, target=0.9))
    run = execute(dish, plate_cloud, plan.indices, plan.yaws,
                  repair=Repairer(plate_cloud, model, plan.indices, plan.yaws, per_press=1, attempts=1))
    planned_only = run.contact[~run.repaired].any(axis=0)
    assert run.repaired.sum() > 0 and (~run.repaired).sum() == len(plan)
    assert list(run.indices[~run.repaired]) == list(plan.indices)  # the plan's presses keep their order
    assert run.coverage > planned_only.mean() + 0.02
    # Each repair is centred on a point the plan expected to clean (and found dirty when it was added).
    assert plan.maps.any(axis=0)[run.indices[run.repaired]].all()
