import dataclasses
import json

import numpy as np
import pytest

from sponge.check.benchmark import BenchmarkSpec, aggregate, markdown_table, placement, run_benchmark
from sponge.check.execute import execute
from sponge.cli import main
from sponge.exceptions import InputError
from sponge.geometry.dishes import make_dish, place_dish
from sponge.geometry.mesh_io import load_dish
from sponge.model.simulated import SimulatedContact
from sponge.perception.camera import capture
from sponge.plan.planner import PlanSettings, plan_coverage

from conftest import ycb

pytestmark = pytest.mark.slow


def test_a_plan_from_the_oracle_gets_exactly_its_predicted_coverage_when_executed():
    # The oracle's maps are the physics' own: executing its plan must reproduce them press by press.
    dish = place_dish(make_dish("plate"), 40.0, [0.05, -0.02, 0.0])
    cloud = capture(dish, 1024)
    plan = plan_coverage(cloud, SimulatedContact(dish),
                         PlanSettings(planner="greedy", centres=6, yaws_deg=(0.0, 90.0), target=None,
                                      fill_gaps=False))
    run = execute(dish, cloud, plan.indices, plan.yaws)
    assert len(plan) >= 2 and run.converged.all()
    assert np.array_equal(run.contact, plan.maps)
    assert run.coverage == pytest.approx(plan.coverage)
    summary = run.summary()
    assert sum(w["new_points"] for w in summary["per_waypoint"]) == int(run.covered.sum())


def test_a_press_whose_force_does_not_settle_is_pressed_again_turned():
    # Found by the benchmark (YCB plate, placement 2): on the crease between floor and rim the
    # press at 90 degrees times out; turned +45 degrees the force settles.
    dish = place_dish(load_dish(ycb("plate"), up_axis="y"), -144.17, [-0.0669, 0.0285, 0.0])
    cloud = capture(dish, 2048)
    run = execute(dish, cloud, [1518], [np.pi / 2], retries=2)
    assert run.retries.tolist() == [1] and run.converged.all() and run.failures == [""]
    assert run.yaws[0] == pytest.approx(np.radians(135.0)) and run.contact[0].sum() > 50
    assert run.summary()["retried_presses"] == 1 and run.summary()["per_waypoint"][0]["yaw_deg"] == 135.0


def test_execute_cli_measures_a_plan(capsys, tmp_path):
    out = tmp_path / "plan"
    assert main(["plan", "--dish", "plate", "--points", "1024", "--centres", "24", "--model", "rigid",
                 "--planner", "greedy", "--target", "0.6", "--out", str(out)]) == 0
    planned = json.loads((out / "plan.json").read_text())
    capsys.readouterr()
    png = tmp_path / "executed.png"
    assert main(["execute", "--plan", str(out / "plan.json"), "--retries", "1", "--json", "--png", str(png)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["waypoints"] == len(planned["waypoints"]) and png.stat().st_size > 0
    # Each point counts once, as new at the first press that touched it.
    assert summary["coverage"] == pytest.approx(sum(w["new_points"] for w in summary["per_waypoint"]) / 1024, abs=1e-6)
    for w, planned_waypoint in zip(summary["per_waypoint"], planned["waypoints"]):
        assert w["retries"] == 1 if not w["converged"] else w["retries"] in (0, 1)  # a failed press: once more
        turn = 45.0 if w["retries"] else 0.0
        assert w["yaw_deg"] == pytest.approx(planned_waypoint["yaw_deg"] + turn, abs=1e-3)


def test_execute_in_passes_wipes_what_the_first_pass_missed(capsys, tmp_path):
    out = tmp_path / "plan"
    assert main(["plan", "--dish", "bowl", "--points", "1024", "--centres", "32", "--target", "0.9",
                 "--out", str(out)]) == 0
    record = json.loads((out / "plan.json").read_text())
    record["waypoints"] = record["waypoints"][:3]  # a plan that leaves most of the bowl dirty
    (out / "short.json").write_text(json.dumps(record))
    capsys.readouterr()
    assert main(["execute", "--plan", str(out / "short.json"), "--passes", "3", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    after = summary["coverage_after_pass"]
    assert summary["passes"] >= 2 and summary["waypoints_per_pass"][0] == 3 and after[0] < 0.6
    assert all(a < b for a, b in zip(after, after[1:])) and after[-1] == summary["coverage"] >= 0.85
    assert summary["waypoints"] == sum(summary["waypoints_per_pass"]) == len(summary["per_waypoint"])
    assert [w["pass"] for w in summary["per_waypoint"]] == sorted(w["pass"] for w in summary["per_waypoint"])
    # A pass stops once the target is met: only the last may end above it by more than its last press.
    assert all(a < 0.9 for a in after[:-1])


def test_execute_with_repair_keeps_the_plan_and_marks_what_it_added(capsys, tmp_path):
    out = tmp_path / "plan"
    assert main(["plan", "--dish", "bowl", "--points", "1024", "--centres", "32", "--target", "0.9",
                 "--out", str(out)]) == 0
    record = json.loads((out / "plan.json").read_text())
    record["waypoints"] = record["waypoints"][:3]
    (out / "short.json").write_text(json.dumps(record))
    capsys.readouterr()
    assert main(["execute", "--plan", str(out / "short.json"), "--repair", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    waypoints = summary["per_waypoint"]
    assert summary["waypoints"] == 3 + summary["repair_presses"] == len(waypoints)
    assert [w["cloud_index"] for w in waypoints if not w["repair"]] == [w["cloud_index"] for w in record["waypoints"]]
    expected = {i for w in record["waypoints"] for i in w["predicted_points"]}
    # A repair press is centred on a point the plan expected one of its presses to clean.
    assert all(w["cloud_index"] in expected for w in waypoints if w["repair"])
    assert summary["coverage"] >= summary["press_coverage"]


def test_execute_refuses_what_it_cannot_run(capsys, tmp_path):
    cloud = capture(make_dish("plate"), 1024)
    np.save(tmp_path / "scan.npy", np.c_[cloud.points, cloud.normals])
    assert main(["plan", "--cloud", str(tmp_path / "scan.npy"), "--segmented", "--model", "rigid", "--planner", "greedy",
                 "--target", "0.5", "--centres", "16", "--out", str(tmp_path / "p")]) == 0
    capsys.readouterr()
    for plan, needle in ((tmp_path / "p" / "plan.json", "no mesh"), (tmp_path / "none.json", "does not exist")):
        assert main(["execute", "--plan", str(plan)]) == 2
        err = capsys.readouterr().err
        assert needle in err and len(err.strip().splitlines()) == 1
    (tmp_path / "bad.json").write_text("{not json")
    assert main(["execute", "--plan", str(tmp_path / "bad.json")]) == 2
    assert "not a JSON plan" in capsys.readouterr().err


def test_quick_benchmark_writes_table_and_resumes(capsys, tmp_path):
    out = tmp_path / "bench"
    assert main(["benchmark", "--quick", "--out", str(out), "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    rows = first["rows"]
    assert {(r["model"], r["planner"]) for r in rows} == {("local", "paper"), ("local", "ilp"),
                                                          ("rigid", "paper"), ("rigid", "ilp")}
    for r in rows:
        assert 0.3 < r["coverage"] <= 1 and r["waypoints"] >= 3
        assert r["first_pass_path_m"] == pytest.approx(r["path_length_m"], abs=2e-4)  # one pass: all of it
    assert "| plate | local | ilp |" in (out / "table.md").read_text()
    assert (out / "coverage_vs_waypoints.png").read_bytes()[:4] == b"\x89PNG"
    before = (out / "results.json").read_bytes()
    assert main(["benchmark", "--quick", "--out", str(out), "--json"]) == 0  # everything done: nothing reruns
    assert (out / "results.json").read_bytes() == before
    assert main(["benchmark", "--quick", "--seed", "5", "--out", str(out)]) == 2  # other settings: refused
    assert (out / "results.json").read_bytes() == before


def test_benchmark_workers_give_the_serial_rows_and_resume(tmp_path):
    # The paper planner with the rigid footprint: no time limit anywhere, so the same plans in any process.
    spec = BenchmarkSpec(dishes=("plate",), placements=2, planners=("paper",), models=("rigid",), target=0.5,
                         points=512, n_sets=2)
    serial = run_benchmark(spec, tmp_path / "serial", log=lambda text: None)
    side_by_side = run_benchmark(spec, tmp_path / "workers", log=lambda text: None, workers=2)
    assert [(r["placement"], r["waypoints"], r["coverage"]) for r in side_by_side] == [
        (r["placement"], r["waypoints"], r["coverage"]) for r in serial]
    assert serial[0]["coverage"] != serial[1]["coverage"]  # two placements, two different runs
    saved = json.loads((tmp_path / "workers" / "results.json").read_text())["rows"]
    assert sorted(r["placement"] for r in saved) == [0, 1]
    before = (tmp_path / "workers" / "results.json").read_bytes()
    assert run_benchmark(spec, tmp_path / "workers", log=lambda text: None, workers=2) == side_by_side
    assert (tmp_path / "workers" / "results.json").read_bytes() == before  # nothing reran
    with pytest.raises(InputError, match="other settings"):  # the candidate yaws are part of what was run
        run_benchmark(dataclasses.replace(spec, yaws_deg=(0.0, 90.0)), tmp_path / "workers", log=lambda text: None)
    assert (tmp_path / "workers" / "results.json").read_bytes() == before
    with pytest.raises(InputError, match="--workers"):
        run_benchmark(spec, tmp_path / "none", workers=0)
    assert not (tmp_path / "none").exists()


def test_aggregate_means_and_placements_are_seeded():
    rows = [dict(dish="a", placement=k, model="local", planner="ilp", coverage=c, predicted_coverage=1.0, target_used=0.98,
                 waypoints=w, path_length_m=1.0, plan_time_s=1.0, failed_presses=0)
            for k, (c, w) in enumerate([(0.9, 10), (1.0, 20)])]
    rows[1].update(failed_presses=1, retried_presses=3)  # rows[0] is from before retries: none counted
    rows[1].update(passes=2, first_pass_coverage=0.96, repair_presses=3)  # rows[0] from before passes: one pass
    rows[1].update(kept_slid_in_presses=2)  # rows[0] from before --reseat kept slid-in sponges: none
    table = {(e["dish"], e["planner"]): e for e in aggregate(rows)}
    assert table[("a", "ilp")]["wiped_again"] == 1 and table[("a", "ilp")]["first_pass_coverage"] == pytest.approx(0.93)
    assert "1 run(s) wiped in more than one pass; after the first 93.00%" in markdown_table(aggregate(rows))
    assert "1.5 of the waypoints added on the way" in markdown_table(aggregate(rows))
    assert table[("a", "ilp")]["coverage"] == pytest.approx(0.95)
    assert table[("a", "ilp")]["failed_presses"] == 1 and table[("a", "ilp")]["retried_presses"] == 3
    assert "| 1 (3) |" in markdown_table(aggregate(rows))
    assert "2 waypoint(s) kept the sponge as it slid in" in markdown_table(aggregate(rows))
    assert table[("all dishes", "ilp")]["waypoints"] == 15
    assert placement(0, "bowl", 3) == placement(0, "bowl", 3) != placement(0, "bowl", 4)


def test_sliding_between_two_presses_wipes_the_band_between_them():
    dish = make_dish("plate")
    cloud = capture(dish, 1024)
    # Short sides facing each other, 12 cm apart: the 7.8 cm wide footprints leave a 4 cm band between.
    a, b = cloud.nearest([-0.06, 0.0, 0.0]), cloud.nearest([0.06, 0.0, 0.0])
    pressed = execute(dish, cloud, [a, b], [np.pi / 2, np.pi / 2])
    slid = execute(dish, cloud, [a, b], [np.pi / 2, np.pi / 2], slide=True)
    assert pressed.converged.all() and slid.converged.all() and not slid.slide_failures[1]
    assert not slid.swept[0].any() and slid.swept[1].sum() > 20
    # The band between the two footprints is wiped only on the way, and everything wiped lies along it.
    between = np.abs(cloud.points[:, 0]) < 0.015
    assert not (pressed.covered & between).any() and (slid.covered & between).sum() > 10
    assert slid.coverage > pressed.coverage
    reach = np.hypot(0.056, 0.039) + 0.01  # the sponge's half diagonal and a margin
    swept_points = cloud.points[slid.swept[1]]
    assert np.all(np.abs(swept_points[:, 1]) < reach) and np.all(np.abs(swept_points[:, 0]) < 0.06 + reach)
    straight = np.linalg.norm(cloud.points[b] - cloud.points[a])  # ~12 cm over the flat floor
    assert straight - 1e-9 <= slid.path_length <= 1.05 * straight


@pytest.mark.parametrize("args,needle", [
    (["--planners", "ilp,magic"], "unknown planner"),
    (["--models", "local,psychic"], "unknown model"),
    (["--models", "paper"], "--paper-model"),
    (["--models", "local", "--local-model", "no/such/folder", "--placements", "1"], "not a model folder"),
    (["--placements", "0"], "at least 1"),
    (["--confidence", "1.5"], "--confidence must be"),
    (["--strokes", "--stroke-trust", "0"], "--stroke-trust must be"),
    (["--cover-search", "-5"], "--cover-search must be"),
    (["--workers", "0"], "--workers must be at least 1"),
    (["--dishes", "teapot"], "unknown dish"),
    (["--dishes", " , "], "--dishes names nothing"),
    (["--models", ""], "--models names nothing"),
    (["--yaws", "0,nan"], "finite"),
])
def test_benchmark_bad_input_is_one_line_and_exit_2(capsys, tmp_path, args, needle):
    assert main(["benchmark", *args, "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "b").exists()


def test_a_course_is_split_so_the_tool_never_turns_more_than_the_limit_a_step():
    from sponge.sim.slide import Course, turning_gently

    tilt = np.radians(40.0)  # the end normal jumps 40 deg, the yaw turns 90 deg over two steps
    course = Course(points=np.array([[0.0, 0, 0], [0.001, 0, 0], [0.002, 0, 0]]),
                    normals=np.array([[0.0, 0, 1], [0.0, 0, 1], [np.sin(tilt), 0, np.cos(tilt)]]),
                    yaws=np.array([0.0, np.pi / 4, np.pi / 2]), lifted="")
    gentle = turning_gently(course, 0.5)
    tilts = np.degrees(np.arccos(np.clip(np.sum(gentle.normals[1:] * gentle.normals[:-1], axis=1), -1, 1)))
    assert tilts.max() <= 0.5 + 1e-9 and np.degrees(np.abs(np.diff(gentle.yaws))).max() <= 0.5 + 1e-9
    assert len(gentle.points) >= 80 + 90  # 40 deg of tilt and 45 deg of spin at 0.5 deg a step at least
    for field in ("points", "normals", "yaws"):
        assert np.allclose(getattr(gentle, field)[[0, -1]], getattr(course, field)[[0, -1]])
    assert gentle.length == pytest.approx(course.length)
    assert np.allclose(np.linalg.norm(gentle.normals, axis=1), 1.0)


def test_the_pressed_sponge_turns_in_place_on_a_bowls_wall_and_settles():
    # Two presses at one point a quarter turn apart: turned in one step the sheared sponge's force
    # did not settle ("pressed again"); turned half a degree a step it arrives settled.
    from sponge.sim.press import press
    from sponge.sim.scene import PressScene
    from sponge.sim.slide import slide

    dish = make_dish("bowl")
    cloud = capture(dish, 1024)
    scene = PressScene(dish)
    point = cloud.nearest([0.05, 0.0, 0.0])
    assert press(scene, cloud, point, 0.0).converged
    turned = slide(scene, cloud, point, 0.0, point, np.pi / 2)
    assert turned.failure == "" and turned.arrival.converged
    assert np.cos(2 * (turned.arrival.yaw - np.pi / 2)) == pytest.approx(1.0)  # a half turn is the same sponge
    assert turned.length == 0.0


def test_a_press_with_no_room_from_above_is_reached_from_the_next_one_when_sliding():
    from sponge.sim.press import blocked_from_above
    from sponge.sim.scene import PressScene

    dish = make_dish("pan")
    cloud = capture(dish, 1024)
    wall = 28  # on the pan's wall, facing the middle: no press fits there from above at any yaw tried
    scene = PressScene(dish)
    assert all(blocked_from_above(scene, cloud, wall, np.radians(y)) for y in (0.0, 45.0, -45.0))
    floor = [cloud.nearest([-0.03, 0.03, 0.0]), cloud.nearest([0.03, 0.03, 0.0])]
    # First in the plan, nothing slides to it: pressed from above, it fails whatever the turn.
    pressed = execute(dish, cloud, [wall, *floor], [0.0, 0.0, 0.0], retries=2)
    assert pressed.indices.tolist() == [wall, *floor] and not pressed.deferred.any()
    assert pressed.failures[0].startswith("blocked") and pressed.retries[0] == 2
    slid = execute(dish, cloud, [wall, *floor], [0.0, 0.0, 0.0], slide=True, retries=2)
    assert slid.indices.tolist() == [floor[0], wall, floor[1]] and slid.deferred.tolist() == [False, True, False]
    assert slid.converged[0] and slid.summary()["deferred_presses"] == 1
    assert slid.slide_failures[1] != "" or slid.converged[1]  # a slide took it there (or tried)


def test_a_press_blocked_at_every_turn_settles_moved_down_the_wall_with_three_retries():
    from sponge.check.execute import MOVE_DOWN_M, down_the_wall
    from sponge.sim.scene import PressScene

    dish = make_dish("pan")
    cloud = capture(dish, 1024)
    wall = 70  # on the pan's wall: no room from above at any turn (the rim is in the sponge's way)
    turned = execute(dish, cloud, [wall], [np.pi / 2], retries=2)
    assert turned.failures[0].startswith("blocked") and not turned.moved.any()
    moved = execute(dish, cloud, [wall], [np.pi / 2], retries=3)
    assert moved.converged.all() and moved.retries.tolist() == [3] and moved.moved.tolist() == [True]
    assert moved.yaws[0] == pytest.approx(np.pi / 2) and moved.contact[0].sum() > 20
    lower = moved.indices[0]
    assert MOVE_DOWN_M[0] <= np.linalg.norm(cloud.points[lower] - cloud.points[wall]) <= MOVE_DOWN_M[1]
    assert cloud.points[lower, 2] < cloud.points[wall, 2]
    summary = moved.summary()
    assert summary["moved_presses"] == 1 and summary["per_waypoint"][0]["cloud_index"] == lower
    # A floor has no "down": nowhere to move to.
    assert down_the_wall(PressScene(dish), cloud, cloud.nearest([0.0, 0.0, 0.0]), 0.0) is None
    with pytest.raises(InputError, match="--retries must be 0..3"):
        execute(dish, cloud, [wall], [0.0], retries=4)


def test_a_reseated_waypoint_is_a_fresh_press_and_the_slid_in_sponge_counts_as_swept():
    # A slid-in sponge can be sheared and touch less than a fresh press; reseating lifts it and
    # presses afresh, so every waypoint's press is the one a static execution makes, to the bit.
    dish = make_dish("plate")
    cloud = capture(dish, 1024)
    a, b = cloud.nearest([-0.05, 0.0, 0.0]), cloud.nearest([0.05, 0.0, 0.0])
    yaws = [np.pi / 2, np.pi / 2]
    pressed = execute(dish, cloud, [a, b], yaws)
    slid = execute(dish, cloud, [a, b], yaws, slide=True)
    reseated = execute(dish, cloud, [a, b], yaws, reseat=True)
    assert pressed.converged.all() and slid.converged.all() and reseated.converged.all()
    assert slid.slide_failures[1] == "" and reseated.slide_failures[1] == ""
    assert np.array_equal(reseated.contact, pressed.contact)
    # The first slide starts from the same fresh press in both runs: its sweep and its arrival count as swept.
    assert np.array_equal(reseated.swept[1], slid.swept[1] | slid.contact[1])
    assert np.all(reseated.covered >= slid.covered) and np.all(reseated.covered >= pressed.covered)
    assert reseated.path_length == pytest.approx(slid.path_length)


def test_a_reseated_waypoint_with_no_room_from_above_keeps_the_slid_in_sponge():
    # On the pan's wall a slide from the floor settles where no fresh press fits from above at any
    # turn: the waypoint keeps the sponge as it slid in, and the next slide starts from that state.
    dish = make_dish("pan")
    cloud = capture(dish, 1024)
    floor, wall, other = cloud.nearest([-0.022, 0.063, 0.0]), 70, cloud.nearest([0.03, 0.03, 0.0])
    yaws = [np.pi / 2] * 3
    slid = execute(dish, cloud, [floor, wall, other], yaws, slide=True, retries=2)
    reseated = execute(dish, cloud, [floor, wall, other], yaws, reseat=True, retries=2)
    assert slid.converged.all() and reseated.converged.all() and slid.slide_failures[1] == ""
    assert reseated.slide_failures[1].startswith("kept as slid in: pressed afresh it failed (blocked")
    assert reseated.retries.tolist() == [0, 2, 0] and reseated.summary()["kept_slid_in_presses"] == 1
    assert reseated.contact[1].sum() > 0 and np.array_equal(reseated.contact[1], slid.contact[1])
    assert np.array_equal(reseated.swept[1], slid.swept[1])
    # The scene is put back as it was: the slide on from the wall is the sliding run's, step for step.
    assert reseated.slide_failures[2] == slid.slide_failures[2]
    assert np.array_equal(reseated.swept[2], slid.swept[2]) and np.array_equal(reseated.contact[2], slid.contact[2])
