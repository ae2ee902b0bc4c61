import csv
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sponge.cli import main
from sponge.exceptions import InputError
from sponge.robot.arm import ARMS, Arm, arm_spec, robots_folder
from sponge.robot.collision import CollisionChecker, Obstacles, cloud_surface, plan_obstacles
from sponge.robot.export import PHASES, export_plan, joint_steps, parse_pose, played, tcp_pose, write_trajectory


@pytest.fixture(scope="module")
def panda():
    return Arm("panda")


@pytest.fixture(scope="module")
def plate_plan(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "plan"
    assert main(["plan", "--dish", "plate", "--points", "1024", "--centres", "24", "--model", "rigid",
                 "--planner", "greedy", "--target", "0.8", "--out", str(out)]) == 0
    return out / "plan.json"


def test_pose_parsing_accepts_rigid_transforms_only(tmp_path):
    pose = parse_pose("0.5,0.1,0.2,0,0,0.7071068,0.7071068")
    assert np.allclose(pose[:3, :3], Rotation.from_euler("z", 90, degrees=True).as_matrix(), atol=1e-6)
    assert np.allclose(pose[:3, 3], [0.5, 0.1, 0.2])
    np.save(tmp_path / "pose.npy", pose)
    assert np.allclose(parse_pose(str(tmp_path / "pose.npy")), pose)
    (tmp_path / "pose.json").write_text(json.dumps({"matrix": pose.tolist()}))
    assert np.allclose(parse_pose(str(tmp_path / "pose.json")), pose)
    for bad, needle in ((np.diag([2.0, 1, 1, 1]), "orthonormal"), (np.diag([1.0, 1, -1, 1]), "orthonormal"),
                        (np.ones((4, 4)), "last row")):
        np.savetxt(tmp_path / "bad.txt", bad)
        with pytest.raises(InputError, match=needle):
            parse_pose(str(tmp_path / "bad.txt"))
    with pytest.raises(InputError, match="unit quaternion"):
        parse_pose("0,0,0,0,0,0,2")
    with pytest.raises(InputError, match="x,y,z,qx"):
        parse_pose("1,2,3")


@pytest.mark.parametrize("robot", ["panda", "ur5", "xarm7", "ur5.urdf"])
def test_export_poses_are_reached_within_the_joint_limits(tmp_path, plate_plan, robot):
    out = tmp_path / "robot"
    args = ["export", "--plan", str(plate_plan), "--object-pose", "0.5,0,0.02,0,0,0,1", "--out", str(out), "--json"]
    if robot.endswith(".urdf"):  # any arm as a URDF file and its tool frame: here the UR5's own
        arm = Arm(arm_spec(str(robots_folder() / ARMS["ur5"].urdf), "tool0"))
        args += ["--robot", str(robots_folder() / ARMS["ur5"].urdf), "--tip-frame", "tool0"]
    else:
        arm = Arm(robot)
        args += ["--robot", robot]
    assert main(args) == 0
    trajectory = json.loads((out / "trajectory.json").read_text())
    record = json.loads(plate_plan.read_text())
    summary = trajectory["summary"]
    assert summary["waypoints"] == len(record["waypoints"]) and summary["reachable"] >= summary["waypoints"] - 2
    assert len(trajectory["joint_names"]) == len(trajectory["start_joints"]) == arm.joints == (6 if "ur5" in robot else 7)
    for w, planned in zip(trajectory["waypoints"], record["waypoints"]):
        if not w["reachable"]:
            continue
        for phase, lift in (("approach", 0.05), ("press", 0.0), ("retreat", 0.05)):
            q = np.asarray(w["phases"][phase]["joints"])
            assert np.all(q >= arm.lower - 1e-9) and np.all(q <= arm.upper + 1e-9)
            reached = arm.forward(q)
            assert np.allclose(reached[:3, 3], w["phases"][phase]["position"], atol=2e-4)
            expected = np.asarray(planned["position"]) + lift * np.asarray(planned["normal"]) + [0.5, 0, 0.02]
            assert np.allclose(reached[:3, 3], expected, atol=2e-4)
            assert np.allclose(reached[:3, 2], -np.asarray(planned["normal"]), atol=2e-3)  # pushes along -normal
    assert summary["max_joint_step_within_rad"] == pytest.approx(joint_steps(trajectory)[1], abs=1e-4)
    assert summary["max_joint_step_within_rad"] < 1.0
    rows = list(csv.reader(open(out / "joints.csv")))
    assert rows[0][3:3 + arm.joints + 1] == [f"q{i + 1}" for i in range(arm.joints)] + ["x"]
    assert rows[1][2] == "start" and len(rows) == 2 + 3 * (summary["reachable"] - summary["colliding"])
    assert summary["collision_checked"] and trajectory["collision_check"]["dish_from"] == "mesh"


@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_the_arm_moves_along_each_approach_and_retreat_without_jumping_to_another_branch(plate_plan, robot):
    # Each phase is solved from the one before it only: the approach, the press 5 cm below it and the
    # retreat are one short joint motion. Solved with restarts, the IK had the Panda turn a joint by
    # 5.4 rad between the approach and the press of one waypoint at 45 cm, the UR5 3.7 rad at 60 cm.
    record, arm = json.loads(plate_plan.read_text()), Arm(robot)
    for distance in (0.3, 0.45, 0.6):
        pose = np.eye(4)
        pose[0, 3] = distance
        trajectory = export_plan(record, pose, arm)
        between, within = joint_steps(trajectory)
        assert trajectory["summary"]["reachable"] >= len(record["waypoints"]) - 2
        assert within < 1.0, (distance, within)
        assert trajectory["summary"]["max_joint_step_between_rad"] == pytest.approx(between, abs=1e-4)
        for w in trajectory["waypoints"]:  # the press as planned, or the same press half turned
            assert not w["reachable"] or np.isclose(w["yaw_deg"] % 360,
                                                   (record["waypoints"][w["order"]]["yaw_deg"] + 180 * w["yaw_flipped"]) % 360)


def test_a_waypoint_out_of_reach_is_tried_half_turned_and_otherwise_reported(panda):
    # 35 cm in front of the base on a wall facing the robot, yaw 30 deg: the wrist runs out of range;
    # the same press with the sponge turned half a turn (210 deg) is reachable. 70 cm out on a wall
    # facing away, no yaw is.
    def waypoint(order, position, normal, yaw):
        return {"order": order, "cloud_index": order, "position": position, "normal": normal, "yaw_deg": yaw}

    wall = [-0.5, 0.0, 0.866]
    record = {"press": {"force": 5.0}, "waypoints": [waypoint(0, [0.35, 0, 0.05], wall, 30.0),
                                                     waypoint(1, [0.7, 0, 0.05], [0.5, 0, 0.866], 0.0)]}
    trajectory = export_plan(record, np.eye(4), panda)
    turned, far = trajectory["waypoints"]
    assert turned["reachable"] and turned["yaw_flipped"] and turned["yaw_deg"] == pytest.approx(210.0)
    press = panda.forward(turned["phases"]["press"]["joints"])
    assert np.allclose(press, tcp_pose(np.eye(4), [0.35, 0, 0.05], wall, np.radians(210.0), 0.0), atol=1e-3)
    assert not far["reachable"] and "joints" not in far["phases"]["press"]
    summary = {k: v for k, v in trajectory["summary"].items() if not k.startswith("max_joint_step")}
    assert summary == {"waypoints": 2, "reachable": 1, "unreachable": 1, "yaw_flipped": 1, "unreachable_orders": [1]}


def test_export_refuses_unreachable_everything_and_bad_poses(capsys, tmp_path, plate_plan):
    out = tmp_path / "far"
    assert main(["export", "--plan", str(plate_plan), "--object-pose", "3,0,0,0,0,0,1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "none of the" in err and len(err.strip().splitlines()) == 1 and not out.exists()
    assert main(["export", "--plan", str(plate_plan), "--object-pose", "0.5,0,0,0,0,0,0", "--out", str(out)]) == 2
    assert "unit quaternion" in capsys.readouterr().err
    urdf = str(robots_folder() / ARMS["ur5"].urdf)
    for args, needle in ((["--robot", "kuka"], "unknown --robot 'kuka'"),
                         (["--robot", str(tmp_path / "arm.urdf"), "--tip-frame", "tool0"], "does not exist"),
                         (["--robot", urdf], "needs --tip-frame"),
                         (["--robot", urdf, "--tip-frame", "hand"], "no frame 'hand'"),
                         (["--robot", "ur5", "--start-joints", "0,1"], "has 6 joints"),
                         (["--robot", "ur5", "--start-joints", "9,0,0,0,0,0"], "outside the ur5's joint limits")):
        assert main(["export", "--plan", str(plate_plan), "--object-pose", "0.5,0,0,0,0,0,1", "--out", str(out),
                     *args]) == 2
        err = capsys.readouterr().err
        assert needle in err and len(err.strip().splitlines()) == 1 and not out.exists()


def _collision_vertices(checker, q):
    """World-frame vertices (mesh vertices, box corners) of the arm's moving collision shapes at ``q``."""
    import pinocchio as pin

    arm = checker.arm
    pin.framesForwardKinematics(arm.model, arm.data, np.asarray(q, float))
    data = pin.GeometryData(checker.geometry)
    pin.updateGeometryPlacements(arm.model, arm.data, checker.geometry, data)
    points = []
    for k, shape in enumerate(checker.geometry.geometryObjects):
        if shape.parentJoint == 0:
            continue
        if hasattr(shape.geometry, "halfSide"):
            local = np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T * shape.geometry.halfSide
        else:
            local = np.asarray(shape.geometry.vertices())
        pose = data.oMg[k]
        points.append(local @ pose.rotation.T + pose.translation)
    return np.vstack(points)


def test_the_collision_check_measures_the_arm_against_the_table(panda):
    # Over a wide flat slab (the "dish": two triangles at the table's height, 30 cm across; the table
    # 15 cm beyond it) the arm's nearest point to the table is its lowest collision vertex above the
    # table: the check's distance must be that height, its placements right for every link of the
    # reduced model. Held 5 cm out no part of the hand is inside the sponge's box.
    side = 0.15
    flat = Obstacles(np.array([[-side, -side, 0], [side, -side, 0], [side, side, 0], [-side, side, 0]], float),
                     np.array([[0, 1, 2], [0, 2, 3]]), 0.0, "mesh")
    pose = np.eye(4)
    pose[:3, 3] = [0.45, 0.0, 0.0]
    arm = Arm("panda", tool_offset=0.05)
    checker = CollisionChecker(arm, flat, pose, clearance=0.01)
    rng = np.random.default_rng(3)
    heights = []
    for depth in (0.12, 0.05, 0.02, 0.0, -0.04):  # the sponge's face above (or into) the slab, tool down
        target = tcp_pose(pose, rng.uniform(-0.05, 0.05, 2).tolist() + [depth], [0, 0, 1], rng.uniform(0, np.pi), 0.0)
        q = arm.inverse(target, arm.guesses())
        vertices = _collision_vertices(checker, q)
        above = np.all(np.abs(vertices[:, :2] - pose[:2, 3]) < side + 0.15, axis=1)
        lowest = vertices[above, 2].min()
        nearest = checker.nearest(q)
        heights.append(lowest)
        assert nearest.distance == pytest.approx(lowest, abs=5e-4), (depth, nearest)
        assert (checker.collision(q) is not None) == (lowest < 0.01)  # within the clearance counts, mesh and box
    assert heights[0] > 0.01 > heights[-1]  # both verdicts were tested
    # Held by its top, the fingertips reach 9 mm into the sponge: with its face on the slab they are
    # nearer than the clearance, but through the sponge, which is meant to touch; the hand is not.
    target = tcp_pose(pose, [0.0, 0.0, 0.0], [0, 0, 1], 0.3, 0.0)
    q = panda.inverse(target, panda.guesses())
    checker = CollisionChecker(panda, flat, pose, clearance=0.01)
    assert _collision_vertices(checker, q)[:, 2].min() < 0.01
    assert checker.collision(q) is None and 0.01 < checker.nearest(q).distance < 0.1


@pytest.fixture(scope="module")
def bowl_plan(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "bowl"
    assert main(["plan", "--dish", "bowl", "--points", "1024", "--centres", "32", "--model", "rigid",
                 "--planner", "greedy", "--target", "0.9", "--out", str(out)]) == 0
    return json.loads((out / "plan.json").read_text())


def test_waypoints_that_would_hit_the_dish_are_left_out_and_the_rest_keep_their_clearance(bowl_plan, panda, tmp_path):
    # Holding the sponge in its fingers, the Panda's hand is 20 cm wide: in a 16 cm bowl it meets the
    # rim on the walls. A 15 cm holder takes it clear.
    pose = np.eye(4)
    pose[:3, 3] = [0.45, 0.0, 0.0]
    held = {}
    for offset in (0.018, 0.15):
        arm = panda if offset == 0.018 else Arm("panda", tool_offset=offset)
        checker = CollisionChecker(arm, plan_obstacles(bowl_plan), pose, sponge_size=bowl_plan["sponge"]["size"])
        trajectory = export_plan(bowl_plan, pose, arm, checker)
        summary = trajectory["summary"]
        held[offset] = summary["colliding"]
        previous = arm.start
        for w in trajectory["waypoints"]:
            if not w["reachable"]:
                continue
            chain = [w["phases"][p]["joints"] for p in PHASES]
            nearest = min(checker.nearest(q).distance for q in chain)
            assert w["clearance_m"] == pytest.approx(nearest, abs=1e-4)
            if played(w):
                assert checker.along(chain) is None and nearest >= checker.clearance
                assert (checker.along([previous, chain[0]]) is None) == ("move_collision" not in w)
                previous = chain[-1]
            else:
                assert w["collision"]["link"] in summary["colliding_links"]
        assert summary["colliding_orders"] == [w["order"] for w in trajectory["waypoints"] if w["reachable"] and not played(w)]
        write = tmp_path / str(offset)
        write_trajectory(write, trajectory)
        rows = list(csv.reader(open(write / "joints.csv")))
        assert len(rows) == 2 + 3 * (summary["reachable"] - summary["colliding"])
    assert held[0.018] >= 3 and held[0.15] < held[0.018]


def test_a_scans_dish_is_its_cloud_as_the_camera_saw_it(bowl, bowl_cloud):
    import trimesh

    faces = cloud_surface(bowl_cloud.points, bowl_cloud.camera_position)
    assert 1.7 * len(bowl_cloud) < len(faces) < 2.1 * len(bowl_cloud)  # ~2 triangles a point, no bridges dropped wrongly
    centres = bowl_cloud.points[faces].mean(axis=1)
    _, distance, _ = trimesh.proximity.closest_point(bowl.mesh, centres)
    assert np.percentile(distance, 99) < 0.002  # the triangles lie on the bowl
    record = {"dish": {"source": {"cloud_path": "scan.ply", "scan_to_dish": np.eye(4).tolist()}},
              "cloud": {"points": bowl_cloud.points.tolist(), "camera_position": bowl_cloud.camera_position.tolist()}}
    obstacles = plan_obstacles(record)
    assert obstacles.dish_from == "cloud" and obstacles.table_height == 0.0 and len(obstacles.faces) == len(faces)


def test_export_clearance_options(capsys, tmp_path, plate_plan):
    out = tmp_path / "robot"
    base = ["export", "--plan", str(plate_plan), "--object-pose", "0.5,0,0.02,0,0,0,1", "--out", str(out)]
    assert main(base + ["--clearance", "-0.01"]) == 2
    err = capsys.readouterr().err
    assert "--clearance must be zero or more" in err and len(err.strip().splitlines()) == 1 and not out.exists()
    assert main(base + ["--no-collision-check", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert "colliding" not in summary and "collision_check" not in json.loads((out / "trajectory.json").read_text())


def test_a_plan_for_an_arm_has_only_presses_it_can_make(tmp_path, capsys):
    # The same bowl planned for the UR5 at 45 cm, and without it: every waypoint of the plan for the
    # arm exports clear of the dish and the table; the plan without it has some that do not.
    pose = ["--object-pose", "0.45,0,0,0,0,0,1"]
    plan = ["plan", "--dish", "bowl", "--points", "1024", "--centres", "24", "--model", "rigid", "--planner", "greedy",
            "--target", "0.9", "--out-of-reach", "scale"]
    exported = {}
    for name, extra in (("free", []), ("ur5", ["--robot", "ur5", *pose])):
        assert main(plan + extra + ["--out", str(tmp_path / name)]) == 0
        assert main(["export", "--plan", str(tmp_path / name / "plan.json"), "--robot", "ur5", *pose,
                     "--out", str(tmp_path / name / "robot"), "--json"]) == 0
        exported[name] = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    record = json.loads((tmp_path / "ur5" / "plan.json").read_text())
    saved = record["robot"]
    assert saved["robot"] == "ur5" and saved["clearance_m"] == 0.005 and saved["candidates_dropped"] > 0
    assert saved["candidates_kept"] + saved["candidates_dropped"] >= record["summary"]["candidates"]
    assert exported["free"]["colliding"] > 0
    assert exported["ur5"]["colliding"] == 0 and exported["ur5"]["reachable"] == exported["ur5"]["waypoints"]
    # Exported for another arm than it was made for, it says so.
    assert main(["export", "--plan", str(tmp_path / "ur5" / "plan.json"), "--robot", "panda", *pose,
                 "--out", str(tmp_path / "ur5" / "panda"), "--json"]) == 0
    assert "the plan was made for the ur5" in capsys.readouterr().err
    # Replanned (here: half the points clean), the plan is for the same arm.
    clean = tmp_path / "clean.txt"
    clean.write_text("\n".join(map(str, range(0, len(record["cloud"]["points"]), 2))))
    assert main(["replan", "--plan", str(tmp_path / "ur5" / "plan.json"), "--clean", str(clean),
                 "--out", str(tmp_path / "again")]) == 0
    assert json.loads((tmp_path / "again" / "plan.json").read_text())["robot"]["object_pose"] == saved["object_pose"]
    capsys.readouterr()
    for extra, needle in ((pose, "--object-pose is for planning with an arm"),
                          (["--robot", "ur5"], "--robot needs --object-pose"),
                          (["--robot", "ur5", "--object-pose", "9,0,0,0,0,0,1"], "can make none of the")):
        assert main(plan + extra + ["--out", str(tmp_path / "bad")]) == 2
        err = capsys.readouterr().err
        assert needle in err and len(err.strip().splitlines()) == 1 and not (tmp_path / "bad").exists(), err


def test_a_chain_is_turned_by_whole_turns_to_start_nearest_the_previous_joints():
    # The UR5's joints have two turns of range (its elbow one): a restart's chain can sit a whole turn
    # from where the arm is; the same poses a whole turn back are reached without winding a joint.
    arm = Arm("ur5")
    rng = np.random.default_rng(2)
    for _ in range(20):
        path = rng.uniform(arm.lower, arm.upper, (3, arm.joints)) * 0.5 + rng.uniform(-0.2, 0.2, (3, arm.joints))
        previous = rng.uniform(arm.lower, arm.upper)
        turned = arm.nearest_turns(path, previous)
        whole = (turned - path) / (2 * np.pi)
        assert np.allclose(whole, np.round(whole)) and np.all(np.ptp(whole, axis=0) < 1e-9)  # whole turns, per joint
        assert np.all(turned >= arm.lower - 1e-9) and np.all(turned <= arm.upper + 1e-9)
        for q, original in zip(turned, path):  # the same poses
            assert np.allclose(arm.forward(q), arm.forward(original), atol=1e-9)
        for j in range(arm.joints):  # no other whole turn within the limits starts nearer
            for k in (-2, -1, 1, 2):
                other = turned[:, j] + 2 * np.pi * k
                if other.min() >= arm.lower[j] and other.max() <= arm.upper[j]:
                    assert abs(turned[0, j] - previous[j]) <= abs(other[0] - previous[j]) + 1e-9
