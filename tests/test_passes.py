import numpy as np
import pytest

from sponge.check.passes import replanner
from sponge.geometry.dishes import make_dish
from sponge.model.rigid import RigidFootprint
from sponge.perception.camera import capture
from sponge.plan.planner import PlanSettings, plan_coverage


@pytest.mark.parametrize("out_of_reach", ["scale", "stop"])
def test_a_later_pass_plans_every_reachable_dirty_point_up_to_the_target(out_of_reach):
    # Few candidates and no gap filling: the rigid footprint reaches 89% of the plate, under the target.
    cloud = capture(make_dish("plate"), 1024)
    model = RigidFootprint()
    settings = PlanSettings(planner="greedy", centres=16, target=0.98, fill_gaps=False, out_of_reach=out_of_reach)
    reachable = plan_coverage(cloud, model, PlanSettings(planner="greedy", centres=16, target=None,
                                                         fill_gaps=False)).covered
    assert 0.8 < reachable.mean() < 0.98
    # A first pass cleaned all but 1.5% of the reachable points: more than "scale" asks of a plan.
    dirty = np.random.default_rng(0).choice(np.flatnonzero(reachable), 14, replace=False)
    clean = reachable.copy()
    clean[dirty] = False
    assert clean.sum() >= np.ceil(0.98 * reachable.sum())
    nothing = (np.zeros(0, int), np.zeros(0), np.zeros((0, len(cloud)), bool))
    plan = replanner(cloud, model, settings)(cloud.points[0], clean, nothing)
    assert len(plan) >= 1 and plan.covered[dirty].all()
    assert not plan.covered[~reachable].any()  # and nothing it cannot reach
