"""A plan in the robot's base frame: approach, press and retreat poses and the joint angles for each.

Tool convention on the robot: the arm's tool frame (``robot.arm``) has z pointing out of the tool
toward the dish (the approach direction, -normal), x along the sponge's long side; so the TCP
rotation is the plan's tool rotation turned half a turn about its x axis.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from sponge.exceptions import InputError
from sponge.plan.plan_file import write_json
from sponge.robot.arm import ARMS, Arm, arm_spec, robots_folder
from sponge.robot.collision import TABLE_MARGIN, CollisionChecker, plan_obstacles
from sponge.sim.frames import tool_rotation

PHASES = ("approach", "press", "retreat")
FLIP_X = np.diag([1.0, -1.0, -1.0])


def parse_pose(text: str) -> np.ndarray:
    """(4, 4) rigid transform from "x,y,z,qx,qy,qz,qw" or from a file holding a 4x4 matrix (.npy/.txt/.json)."""
    path = Path(text)
    if path.is_file():
        try:
            if path.suffix == ".npy":
                matrix = np.load(path, allow_pickle=False)
            elif path.suffix == ".json":
                loaded = json.loads(path.read_text())
                matrix = loaded["matrix"] if isinstance(loaded, dict) else loaded
            else:
                matrix = np.loadtxt(path)
            matrix = np.asarray(matrix, dtype=float)
        except (ValueError, KeyError, TypeError, OSError) as exc:
            raise InputError(f"could not read a 4x4 matrix from {text!r}: {exc}".splitlines()[0]) from None
        if matrix.shape != (4, 4):
            raise InputError(f"the pose file {text!r} holds a {matrix.shape} array; it needs a 4x4 matrix")
        return check_rigid(matrix)
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 7 or not np.all(np.isfinite(values)):
        raise InputError(f"--object-pose must be x,y,z,qx,qy,qz,qw or a 4x4 matrix file, got {text!r}")
    quaternion = np.asarray(values[3:])
    if abs(np.linalg.norm(quaternion) - 1) > 1e-3:
        raise InputError(f"the quaternion in --object-pose has norm {np.linalg.norm(quaternion):.4f}; "
                         "a rotation needs a unit quaternion")
    matrix = np.eye(4)
    matrix[:3, :3] = Rotation.from_quat(quaternion).as_matrix()
    matrix[:3, 3] = values[:3]
    return matrix


def check_rigid(matrix: np.ndarray) -> np.ndarray:
    rotation = matrix[:3, :3]
    if not np.all(np.isfinite(matrix)) or not np.allclose(matrix[3], [0, 0, 0, 1], atol=1e-9):
        raise InputError("the object pose is not a rigid transform (its last row must be 0 0 0 1)")
    if not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-5) or np.linalg.det(rotation) < 0:
        raise InputError("the object pose is not a rigid transform: its rotation is not orthonormal with "
                         "determinant +1 (no scaling, shearing or mirroring)")
    return matrix


def tcp_pose(object_pose: np.ndarray, position, normal, yaw: float, lift: float) -> np.ndarray:
    """(4, 4) base-frame pose of the sponge's face ``lift`` metres above a press point along its normal."""
    pose = np.eye(4)
    pose[:3, :3] = tool_rotation(normal, yaw) @ FLIP_X
    pose[:3, 3] = np.asarray(position) + lift * np.asarray(normal)
    return object_pose @ pose


def _pose_record(pose: np.ndarray) -> dict:
    return {"position": np.round(pose[:3, 3], 6).tolist(),
            "quaternion": np.round(Rotation.from_matrix(pose[:3, :3]).as_quat(), 8).tolist()}


def export_plan(record: dict, object_pose: np.ndarray, arm: Arm | None = None,
                checker: CollisionChecker | None = None) -> dict:
    """Base-frame poses and joint angles of every waypoint of a plan record.

    The sponge is symmetric under a half turn, so each waypoint is solved at its yaw and half turned
    (the same press); the one whose joints move least from the previous waypoint's is kept (the
    other where only one is reachable). A waypoint's phases are one chain (``_chain``). With a
    ``checker`` a chain must also keep the arm clear of the dish and the table (the other half turn
    or another IK branch is tried before a waypoint is given up as colliding), and a waypoint that
    collides either way is left out of the joint sequence, as an unreachable one is; of two clear
    half turns, one whose move from the previous waypoint (a joint-space straight line) is clear too
    wins, and a move that is not is reported (``move_collision``): a motion planner must plan it.
    """
    arm = arm or Arm("panda")
    asked, checker = checker is not None, checker if checker is not None and checker.links else None
    approach, retreat = record.get("approach_offset_m", 0.05), record.get("retreat_offset_m", 0.05)
    lifts = {"approach": approach, "press": 0.0, "retreat": retreat}
    previous = arm.start
    waypoints = []
    for w in record["waypoints"]:
        entry = {"order": w["order"], "cloud_index": w["cloud_index"], "reachable": False, "yaw_flipped": False}
        options = []
        for flipped in (False, True):
            yaw = np.radians(w["yaw_deg"]) + (np.pi if flipped else 0.0)
            poses = [tcp_pose(object_pose, w["position"], w["normal"], yaw, lifts[phase]) for phase in PHASES]
            chain, contact = _chain(arm, poses, arm.guesses(previous, seed=0), checker)
            if chain is not None:
                chain = arm.nearest_turns(chain, previous)  # a restart's branch can lie a whole turn away
                phases = {phase: {**_pose_record(pose), "joints": np.round(q, 6).tolist()}
                          for phase, pose, q in zip(PHASES, poses, chain)}
                # The move there from the previous waypoint, in joint space as joints.csv plays it.
                move = None if checker is None else checker.along([previous, chain[0]])
                options.append((contact is not None, move is not None, _joint_travel(previous, phases), flipped,
                                yaw, phases, contact, move))
        if options:
            collides, _, _, flipped, yaw, phases, contact, move = min(options, key=lambda option: option[:3])
            entry.update(reachable=True, yaw_flipped=flipped, yaw_deg=float(np.degrees(yaw)), phases=phases)
            if checker is not None:
                nearest = min((checker.nearest(phases[p]["joints"]) for p in PHASES), key=lambda c: c.distance)
                entry.update(collision_free=not collides, clearance_m=round(nearest.distance, 4))
                if collides:
                    entry["collision"] = _contact_record(contact)
                elif move is not None:
                    entry["move_collision"] = _contact_record(move)
            if not collides:
                previous = np.asarray(phases["retreat"]["joints"])
        else:
            entry["phases"] = {p: _pose_record(tcp_pose(object_pose, w["position"], w["normal"],
                                                       np.radians(w["yaw_deg"]), lifts[p])) for p in PHASES}
        waypoints.append(entry)
    reachable = [w for w in waypoints if w["reachable"]]
    summary = {"waypoints": len(waypoints), "reachable": len(reachable),
               "unreachable": len(waypoints) - len(reachable),
               "yaw_flipped": sum(w["yaw_flipped"] for w in reachable),
               "unreachable_orders": [w["order"] for w in waypoints if not w["reachable"]]}
    if asked:
        summary["collision_checked"] = checker is not None  # False: the URDF has no collision geometry
    if checker is not None:
        clear = [w for w in reachable if w["collision_free"]]
        colliding = [w for w in reachable if not w["collision_free"]]
        links = sorted({w["collision"]["link"] for w in colliding})
        summary.update(colliding=len(colliding),
                       colliding_orders=[w["order"] for w in colliding], colliding_links=links,
                       colliding_moves=[w["order"] for w in clear if "move_collision" in w],
                       min_clearance_m=min((w["clearance_m"] for w in clear), default=None))
    trajectory = {"schema": "sponge.trajectory/1", "robot": arm.name, "tip_frame": arm.spec.tip,
                  "joint_names": arm.joint_names, "object_pose": np.round(object_pose, 9).tolist(),
                  "start_joints": arm.start.tolist(), "press_force_n": record["press"]["force"],
                  "tool_offset_m": arm.tool_offset, "summary": summary, "waypoints": waypoints}
    if checker is not None:
        o = checker.obstacles
        trajectory["collision_check"] = {"clearance_m": checker.clearance, "dish_from": o.dish_from,
                                         "table_height_m": round(o.table_height, 6), "table_margin_m": TABLE_MARGIN,
                                         "links": checker.links}
    between, within = joint_steps(trajectory)
    summary.update(max_joint_step_between_rad=round(between, 4), max_joint_step_within_rad=round(within, 4))
    return trajectory


def _chain(arm: Arm, poses, guesses, checker: CollisionChecker | None = None):
    """Joint angles for the approach, press and retreat poses in turn, each phase solved from the one
    before it only, so that the arm moves along its straight approach and retreat without a jump to
    another branch of its inverse kinematics; the approach from each guess until a whole chain is
    found, and with a ``checker`` one along which the arm stays clear.

    Returns the chain (None if none is found) and, where every chain found collides, the first one's
    ``Contact`` (None: clear, or not checked).
    """
    first = None, None
    for guess in guesses:
        # With a colliding chain in hand to report, a guess is given up at its first collision: the
        # same verdict as checking its whole chain, without solving the phases after it.
        early = checker is not None and first[0] is not None
        chain, contact = [], None
        for pose in poses:
            q = arm.inverse(pose, [chain[-1] if chain else guess])
            if q is None:
                break
            chain.append(q)
            if early:
                contact = checker.along(chain[-2:])
                if contact is not None:
                    break
        if len(chain) < len(poses) or contact is not None:
            continue
        if checker is not None and not early:
            contact = checker.along(chain)
        if contact is None:
            return chain, None
        first = chain, contact
    return first


# The guesses a plan's presses are tried from before they are dropped (``PressFilter``): the start
# pose and the first of the export's seeded restarts, so that every press kept is one the export
# finds (from the same guess the IK and the check give the same chain).
FILTER_RESTARTS = 2


class PressFilter:
    """Which candidate presses an arm can make, for ``plan_coverage(admissible=...)``.

    A press is kept where its approach, press and retreat (``approach`` / ``retreat`` m along the
    normal) are one chain from the arm's start pose or ``FILTER_RESTARTS`` seeded restarts, at its
    yaw or half turned, and, with a ``checker``, clear of the dish and the table.
    """

    def __init__(self, arm: Arm, object_pose: np.ndarray, points: np.ndarray, normals: np.ndarray,
                 checker: CollisionChecker | None = None, approach: float = 0.05, retreat: float = 0.05):
        self.arm, self.object_pose, self.checker = arm, np.asarray(object_pose, dtype=float), checker
        self.points, self.normals, self.lifts = points, normals, (approach, 0.0, retreat)
        self.kept = self.dropped = 0

    def __call__(self, indices, yaws) -> np.ndarray:
        mask = np.array([self.feasible(int(i), float(y)) for i, y in zip(indices, yaws)], dtype=bool)
        self.kept += int(mask.sum())
        self.dropped += int((~mask).sum())
        return mask

    @classmethod
    def from_record(cls, record: dict) -> PressFilter | None:
        """The filter a plan record was made with (``record``'s "robot"; None: made without one)."""
        saved = record.get("robot")
        if not saved:
            return None
        named = ARMS.get(saved["robot"])
        same = named is not None and (robots_folder() / named.urdf) == Path(saved["urdf"])
        arm = Arm(arm_spec(saved["robot"] if same else saved["urdf"], saved["tip_frame"], saved["start_joints"]),
                  tool_offset=saved["tool_offset_m"])
        pose = np.asarray(saved["object_pose"], dtype=float)
        checker = None if saved["clearance_m"] is None else CollisionChecker(
            arm, plan_obstacles(record), pose, saved["clearance_m"], record["sponge"]["size"])
        return cls(arm, pose, np.asarray(record["cloud"]["points"], float), np.asarray(record["cloud"]["normals"], float),
                   checker, record.get("approach_offset_m", 0.05), record.get("retreat_offset_m", 0.05))

    def record(self) -> dict:
        """What ``plan.json`` records of the arm the plan was made for."""
        checker = self.checker
        return {"robot": self.arm.name, "urdf": str(self.arm.urdf_path), "tip_frame": self.arm.spec.tip,
                "start_joints": self.arm.start.tolist(),
                "object_pose": np.round(self.object_pose, 9).tolist(), "tool_offset_m": self.arm.tool_offset,
                "clearance_m": None if checker is None else checker.clearance,
                "candidates_kept": self.kept, "candidates_dropped": self.dropped}

    def feasible(self, index: int, yaw: float) -> bool:
        for turn in (0.0, np.pi):
            poses = [tcp_pose(self.object_pose, self.points[index], self.normals[index], yaw + turn, lift)
                     for lift in self.lifts]
            guesses = self.arm.guesses(None, restarts=FILTER_RESTARTS, seed=0)
            chain, contact = _chain(self.arm, poses, guesses, self.checker)
            if chain is not None and contact is None:
                return True
        return False


def _contact_record(contact) -> dict:
    return {"link": contact.link, "obstacle": contact.obstacle, "distance_m": round(contact.distance, 4)}


def played(waypoint: dict) -> bool:
    """Whether a waypoint is in the joint sequence: reachable and, where checked, clear of collisions."""
    return waypoint["reachable"] and waypoint.get("collision_free", True)


def _joint_travel(previous, phases: dict) -> float:
    """The largest joint turn (rad) along previous -> approach -> press -> retreat."""
    path = np.array([previous, *(phases[p]["joints"] for p in PHASES)])
    return float(np.abs(np.diff(path, axis=0)).max())


def joint_steps(trajectory: dict) -> tuple[float, float]:
    """The largest joint turn (rad) from one waypoint's retreat to the next one's approach (the first
    from the start pose), and the largest within a waypoint's approach, press and retreat."""
    between, within, previous = 0.0, 0.0, np.asarray(trajectory["start_joints"])
    for w in trajectory["waypoints"]:
        if not played(w):
            continue
        path = np.array([w["phases"][p]["joints"] for p in PHASES])
        between = max(between, float(np.abs(path[0] - previous).max()))
        within = max(within, float(np.abs(np.diff(path, axis=0)).max()))
        previous = path[-1]
    return between, within


def write_trajectory(out: str | Path, trajectory: dict) -> None:
    """``trajectory.json`` and ``joints.csv`` (the phases of the waypoints ``played``, in order, from the start pose)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "trajectory.json", trajectory)
    tmp = out / ".joints.csv.tmp"
    with open(tmp, "w", newline="") as f:
        writer = csv.writer(f)
        joints = len(trajectory["start_joints"])
        writer.writerow(["step", "waypoint", "phase", *[f"q{i + 1}" for i in range(joints)], "x", "y", "z",
                         "qx", "qy", "qz", "qw"])
        writer.writerow([0, "", "start", *trajectory["start_joints"], *[""] * 7])
        step = 1
        for w in trajectory["waypoints"]:
            if not played(w):
                continue
            for phase in PHASES:
                p = w["phases"][phase]
                writer.writerow([step, w["order"], phase, *p["joints"], *p["position"], *p["quaternion"]])
                step += 1
    tmp.replace(out / "joints.csv")
