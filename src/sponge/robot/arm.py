"""Robot arms from URDF files and their inverse kinematics to the sponge's face (pinocchio).

Named arms come with example-robot-data (``ARMS``: the Franka Panda, Universal Robots' UR3 / UR5 /
UR10, UFactory's xArm 7); any other arm is a URDF file and the name of its tool frame (z pointing out
of the tool, toward what it presses). Joints off the chain from the base to the tool frame (a
gripper's fingers) are locked at their neutral position. A frame ``sponge_face`` sits
``tool_offset`` beyond the tool frame along its z axis: the face of the sponge that touches the
dish, for a sponge held at the tool frame.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from pathlib import Path

import numpy as np

from sponge.exceptions import InputError

_EYE6 = np.eye(6)


@dataclasses.dataclass(frozen=True)
class ArmSpec:
    """An arm: its URDF, the frame that holds the sponge and a start pose.

    Attributes:
        name: What ``trajectory.json`` calls it.
        urdf: Path of the URDF, or one relative to example-robot-data's ``robots`` folder.
        tip: The tool frame (the sponge is pressed along its z).
        start: Joint angles of the arm's usual start pose (the trajectory begins there and the IK's
            first guess is it); None: the middle of every joint's range.
        reach: About how far from the base the arm presses comfortably (m), for error messages.
    """

    name: str
    urdf: str
    tip: str
    start: tuple | None = None
    reach: tuple = (0.3, 0.8)


# Start poses with the tool pointing down: Franka's "ready" pose, UR's usual home, the xArm 7 bent
# at its joints 4 and 6.
ARMS = {
    "panda": ArmSpec("panda", "panda_description/urdf/panda.urdf", "panda_hand_tcp",
                     (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785), (0.3, 0.8)),
    "ur3": ArmSpec("ur3", "ur_description/urdf/ur3_robot.urdf", "tool0",
                   (0.0, -1.571, 1.571, -1.571, -1.571, 0.0), (0.15, 0.45)),
    "ur5": ArmSpec("ur5", "ur_description/urdf/ur5_robot.urdf", "tool0",
                   (0.0, -1.571, 1.571, -1.571, -1.571, 0.0), (0.25, 0.8)),
    "ur10": ArmSpec("ur10", "ur_description/urdf/ur10_robot.urdf", "tool0",
                    (0.0, -1.571, 1.571, -1.571, -1.571, 0.0), (0.35, 1.2)),
    "xarm7": ArmSpec("xarm7", "xarm_description/urdf/xarm7.urdf", "link_eef",
                     (0.0, 0.0, 0.0, 1.571, 0.0, 1.571, 0.0), (0.25, 0.65)),
}


@functools.cache
def robots_folder() -> Path:
    """example-robot-data's robot descriptions (data only: the package has no Python module)."""
    import sysconfig

    return Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"


def arm_spec(robot: str, tip: str | None = None, start=None) -> ArmSpec:
    """The spec of a named arm (``ARMS``) or of a URDF file with its tool frame ``tip``.

    ``tip`` and ``start`` replace a named arm's own when given.
    """
    if robot in ARMS:
        spec = ARMS[robot]
    elif robot.lower().endswith(".urdf"):
        if not Path(robot).is_file():
            raise InputError(f"URDF file {robot!r} does not exist")
        if tip is None:
            raise InputError("a URDF file needs --tip-frame: the frame that holds the sponge (z toward the dish)")
        spec = ArmSpec(Path(robot).stem, str(Path(robot).resolve()), tip, None, (0.0, float("inf")))
    else:
        raise InputError(f"unknown --robot {robot!r}; use one of {', '.join(ARMS)} or a .urdf file")
    return dataclasses.replace(spec, tip=tip or spec.tip, start=spec.start if start is None else tuple(start))


class Arm:
    """Forward and inverse kinematics of an arm to the sponge's face.

    Args:
        spec: Which arm (``arm_spec``), or the name of one in ``ARMS``.
        tool_offset: Distance from the tool frame to the sponge's pressing face along its z (m).
    """

    def __init__(self, spec: ArmSpec | str = "panda", tool_offset: float = 0.018):
        import pinocchio as pin

        spec = arm_spec(spec) if isinstance(spec, str) else spec
        path = Path(spec.urdf) if Path(spec.urdf).is_absolute() else robots_folder() / spec.urdf
        if not path.is_file():
            raise InputError(f"the {spec.name} URDF is missing ({path}); install example-robot-data")
        try:
            full = pin.buildModelFromUrdf(str(path))
        except (RuntimeError, ValueError) as exc:
            raise InputError(f"could not read the URDF {str(path)!r}: {exc}".splitlines()[0]) from None
        if not full.existFrame(spec.tip):
            ends = [f.name for f in full.frames if f.type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME)][-4:]
            raise InputError(f"the URDF {path.name} has no frame {spec.tip!r}; give --tip-frame one of its "
                             f"frames (its last ones: {', '.join(ends)})")
        tip = full.frames[full.getFrameId(spec.tip)]
        chain = set(full.supports[tip.parentJoint])
        locked = [j for j in range(1, full.njoints) if j not in chain]
        model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
        if model.nq != model.nv:
            raise InputError(f"the URDF {path.name} has continuous joints (angles kept as cos/sin); use a version "
                             "with joint limits")
        if model.nq == 0:
            raise InputError(f"no joint of the URDF {path.name} moves the frame {spec.tip!r}")
        tip = model.frames[model.getFrameId(spec.tip)]
        self.spec, self.tool_offset, self.urdf_path = spec, tool_offset, path
        self._full, self._locked = full, locked
        face = pin.SE3(np.eye(3), np.array([0.0, 0.0, tool_offset]))
        self.frame = model.addFrame(pin.Frame("sponge_face", tip.parentJoint, tip.placement * face,
                                              pin.FrameType.OP_FRAME))
        self.model, self.data = model, model.createData()
        # No pose farther than this from the first joint is reachable: the chain's link lengths added up.
        tip_frame = model.frames[self.frame]
        chain_links = [model.jointPlacements[j].translation for j in model.supports[tip_frame.parentJoint].tolist()[2:]]
        self.base = model.jointPlacements[1].translation.copy()
        self.max_reach = float(sum(np.linalg.norm(t) for t in chain_links) + np.linalg.norm(tip_frame.placement.translation))
        self.lower, self.upper = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
        self.joint_names = [model.names[j] for j in range(1, model.njoints)]
        # Revolute joints (RX/RY/RZ, RevoluteUnaligned): turned by a whole turn they give the same pose.
        self.revolute = np.array([model.joints[j].shortname().startswith("JointModelR")
                                  for j in range(1, model.njoints)])
        if spec.start is None:
            self.start = np.where(np.isfinite(self.lower + self.upper), (self.lower + self.upper) / 2, 0.0)
        else:
            self.start = np.asarray(spec.start, dtype=float)
            if self.start.shape != (model.nq,):
                raise InputError(f"--start-joints gives {len(self.start)} angles; the {spec.name} has {model.nq} "
                                 f"joints ({', '.join(self.joint_names)})")
            if np.any(self.start < self.lower - 1e-9) or np.any(self.start > self.upper + 1e-9):
                raise InputError(f"--start-joints lies outside the {spec.name}'s joint limits")
        self._pin = pin

    def collision_geometry(self):
        """The URDF's collision geometry on this arm's joints (a pinocchio ``GeometryModel``; empty where
        the URDF has none). Meshes named ``package://NAME/...`` are looked up in example-robot-data's
        folder, above the URDF and on ``ROS_PACKAGE_PATH``."""
        pin = self._pin
        folders = [str(robots_folder().parents[1]), *map(str, list(self.urdf_path.parents)[:4]),
                   *filter(None, os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep))]
        try:
            geometry = pin.buildGeomFromUrdf(self._full, str(self.urdf_path), pin.GeometryType.COLLISION,
                                             package_dirs=folders)
        except (RuntimeError, ValueError) as exc:
            raise InputError(f"could not load the collision meshes of {self.urdf_path.name}: {exc}".splitlines()[0]) from None
        if self._locked:
            _, (geometry,) = pin.buildReducedModel(self._full, [geometry], self._locked, pin.neutral(self._full))
        return geometry

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def joints(self) -> int:
        return self.model.nq

    def forward(self, q) -> np.ndarray:
        """(4, 4) pose of the sponge's face in the base frame."""
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.data.oMf[self.frame].homogeneous.copy()

    def inverse(self, target: np.ndarray, guesses, tolerance=(1e-4, 1e-3), iterations: int = 300,
                damping: float = 1e-6, max_step: float = 0.2, rest_gain: float = 0.2) -> np.ndarray | None:
        """Joint angles within the limits that put the sponge's face at ``target`` (4x4), or None.

        Damped least squares from each guess in turn (the first that converges wins); joints are
        kept inside their limits at every step, and no joint turns by more than ``max_step`` radians
        a step, so the solution is the one the guess leads to, not one a long step jumped to. An arm
        with more joints than the six a pose fixes (the Panda, the xArm 7) is pulled, in the task's
        null space, toward the guess it started from by ``rest_gain`` of the difference a step: it
        ends as near its guess as the pose allows instead of drifting along its self-motion.
        """
        pin = self._pin
        if np.linalg.norm(np.asarray(target[:3, 3], dtype=float) - self.base) > self.max_reach:
            return None  # beyond what the links can span: no need to search
        goal = pin.SE3(np.asarray(target[:3, :3], dtype=float), np.asarray(target[:3, 3], dtype=float))
        redundant = self.model.nv > 6
        for guess in guesses:
            rest = np.clip(np.asarray(guess, dtype=float), self.lower, self.upper)
            q = rest.copy()
            for _ in range(iterations):
                pin.framesForwardKinematics(self.model, self.data, q)
                offset = self.data.oMf[self.frame].actInv(goal)
                error = pin.log(offset).vector
                if np.linalg.norm(error[:3]) < tolerance[0] and np.linalg.norm(error[3:]) < tolerance[1]:
                    return q
                jacobian = pin.computeFrameJacobian(self.model, self.data, q, self.frame, pin.LOCAL)
                jacobian = pin.Jlog6(offset) @ jacobian
                gram = jacobian @ jacobian.T + damping * _EYE6
                if redundant:  # the task step and the pull's part in the task space, in one solve
                    pull = rest_gain * (rest - q)
                    both = np.linalg.solve(gram, np.column_stack([error, jacobian @ pull]))
                    step = jacobian.T @ (both[:, 0] - both[:, 1]) + pull
                else:
                    step = jacobian.T @ np.linalg.solve(gram, error)
                largest = np.abs(step).max()
                if largest > max_step:
                    step *= max_step / largest
                q = np.clip(pin.integrate(self.model, q, step), self.lower, self.upper)
        return None

    def nearest_turns(self, path, previous) -> np.ndarray:
        """``path`` ((P, J) joint angles) with each revolute joint turned by the whole turns that bring
        its first angle nearest to ``previous`` while every angle stays within the limits: the same
        poses, reached without winding a joint round (a UR wrist has two turns of range)."""
        path = np.array(path, dtype=float)
        for j in np.flatnonzero(self.revolute):
            options = [path[:, j] + 2 * np.pi * k for k in (-2, -1, 0, 1, 2)]
            options = [o for o in options if o.min() >= self.lower[j] - 1e-9 and o.max() <= self.upper[j] + 1e-9]
            if options:
                path[:, j] = min(options, key=lambda o: abs(o[0] - previous[j]))
        return path

    def guesses(self, previous=None, restarts: int = 6, seed: int = 0):
        """Start points for the IK: the previous solution, the start pose, then seeded random ones."""
        if previous is not None:
            yield previous
        yield self.start
        rng = np.random.default_rng(seed)
        low, high = np.maximum(self.lower, -np.pi), np.minimum(self.upper, np.pi)  # no draws at +-1e10 or 2 turns out
        for _ in range(restarts):
            yield rng.uniform(low, high)
