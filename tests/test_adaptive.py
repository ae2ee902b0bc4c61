import numpy as np
import pytest

from sponge.check.adaptive import AdaptiveRepair, TrustCheck, missed_share
from sponge.check.execute import NewCourse, execute
from sponge.check.repair import Repairer
from sponge.geometry.dishes import make_dish
from sponge.model.rigid import RigidFootprint
from sponge.perception.camera import capture
from sponge.plan.planner import PlanSettings, plan_coverage

SETTINGS = PlanSettings(planner="greedy", centres=48, target=0.9)


@pytest.fixture(scope="module")
def plate_cloud():
    return capture(make_dish("plate"), 1024)


@pytest.fixture(scope="module")
def plan(plate_cloud):
    return plan_coverage(plate_cloud, RigidFootprint(), SETTINGS)


def _made(plan, count, maps=None):
    return plan.indices[:count], plan.yaws[:count], plan.maps[:count] if maps is None else maps


def test_missed_share_is_the_dirty_part_of_what_the_presses_were_predicted_to_clean(plate_cloud, plan):
    model = RigidFootprint()
    expected = plan.maps[:3].any(axis=0)
    assert missed_share(model, plate_cloud, _made(plan, 3), expected) == 0.0
    assert missed_share(model, plate_cloud, _made(plan, 3), np.zeros(len(plate_cloud), bool)) == 1.0
    clean = expected.copy()
    clean[np.flatnonzero(expected)[:10]] = False
    assert missed_share(model, plate_cloud, _made(plan, 3), clean) == pytest.approx(10 / expected.sum())
    # A press that touched nothing (it failed) is no evidence about the model.
    failed = plan.maps[:4].copy()
    failed[3] = False
    assert missed_share(model, plate_cloud, _made(plan, 4, failed), clean) == pytest.approx(10 / expected.sum())


def test_the_check_keeps_a_plan_whose_first_presses_held_and_repairs_it(plate_cloud, plan):
    check = TrustCheck(plate_cloud, RigidFootprint(), SETTINGS, plan.indices, plan.yaws, probe=3)
    remaining = [(int(i), float(y)) for i, y in zip(plan.indices[2:], plan.yaws[2:])]
    assert check(_made(plan, 2), plan.maps[:2].any(axis=0), remaining) == [] and check.missed is None
    # The first three presses cleaned all they were meant to but for a 2-point corner: the plan holds.
    clean = plan.maps[:3].any(axis=0)
    clean[np.flatnonzero(clean)[:2]] = False
    answer = check(_made(plan, 3), clean, remaining[1:])
    assert isinstance(answer, list) and not check.switched
    assert check.missed == pytest.approx(2 / plan.maps[:3].any(axis=0).sum())
    # From then on it repairs: a press that touched nothing is made good.
    nothing = plan.maps[:4].copy()
    nothing[3] = False
    assert len(check(_made(plan, 4, nothing), clean, remaining[2:])) >= 1


def test_the_check_plans_the_rest_again_where_the_first_presses_missed_too_much(plate_cloud, plan):
    model = RigidFootprint()
    check = TrustCheck(plate_cloud, model, SETTINGS, plan.indices, plan.yaws, probe=3, confidence=0.9)
    predicted = plan.maps[:3].any(axis=0)
    clean = predicted & (np.arange(len(plate_cloud)) % 4 != 0)  # a quarter of it left dirty
    answer = check(_made(plan, 3, plan.maps[:3] & clean), clean, [])
    assert isinstance(answer, NewCourse) and check.switched and check.missed > check.limit
    assert len(answer.presses) > 0
    new = model.predict_maps(plate_cloud, [i for i, _ in answer.presses], [y for _, y in answer.presses])
    reachable = plan_coverage(plate_cloud, model, SETTINGS).unreachable
    # The new course covers the target's share of the reachable points, counting what is clean.
    assert (clean | new.any(axis=0)).mean() >= 0.9 * (1 - len(reachable) / len(plate_cloud)) - 1e-9
    # Without repairs from then on.
    assert check(_made(plan, 4), clean, answer.presses[1:]) == []


def test_later_passes_are_repaired_as_usual(plate_cloud, plan):
    hooks = AdaptiveRepair(plate_cloud, RigidFootprint(), SETTINGS)
    assert isinstance(hooks(plan.indices, plan.yaws, None), TrustCheck) and not hooks.switched
    assert isinstance(hooks(plan.indices[:2], plan.yaws[:2], _made(plan, 3)), Repairer)


@pytest.mark.slow
def test_execute_follows_a_new_course(plate_cloud, plan):
    first, second, dropped = (int(i) for i in plan.indices[:3])
    asked = []

    def hook(made, clean, remaining):
        asked.append(len(made[0]))
        return NewCourse([(dropped, 0.0)]) if len(made[0]) == 1 else []

    run = execute(make_dish("plate"), plate_cloud, [first, second], [0.0, 0.0], repair=hook)
    assert list(run.indices) == [first, dropped] and not run.repaired.any()
    assert run.converged.all() and asked == [1, 2]
    # The press was made where the new course said.
    touched = plate_cloud.points[run.contact[1]]
    assert len(touched) and np.linalg.norm(touched.mean(axis=0) - plate_cloud.points[dropped]) < 0.03
