"""The Franka Emika Panda (URDF from example-robot-data) and its inverse kinematics (pinocchio).

The fingers are locked; a frame ``sponge_face`` sits ``tool_offset`` beyond the hand's TCP along its
z axis: the face of the sponge that touches the dish, for a sponge held at the TCP.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from sponge.exceptions import InputError

# Franka's "ready" pose: the usual start of a motion, and the first guess of the IK.
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


@functools.cache
def panda_urdf() -> Path:
    """The Panda's URDF as example-robot-data installs it (data only: it has no Python module)."""
    import sysconfig

    root = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
    path = root / "panda_description" / "urdf" / "panda.urdf"
    if not path.is_file():
        raise InputError(f"the Panda's URDF is missing ({path}); install example-robot-data")
    return path


class Panda:
    """Forward and inverse kinematics of the arm to the sponge's face.

    Args:
        tool_offset: Distance from the hand's TCP to the sponge's pressing face along the TCP's z (m).
    """

    joints = 7

    def __init__(self, tool_offset: float = 0.018):
        import pinocchio as pin

        full = pin.buildModelFromUrdf(str(panda_urdf()))
        locked = [full.getJointId(name) for name in ("panda_finger_joint1", "panda_finger_joint2")]
        model = pin.buildReducedModel(full, locked, pin.neutral(full))
        tcp = model.frames[model.getFrameId("panda_hand_tcp")]
        self.tool_offset = tool_offset
        face = pin.SE3(np.eye(3), np.array([0.0, 0.0, tool_offset]))
        self.frame = model.addFrame(pin.Frame("sponge_face", tcp.parentJoint, tcp.placement * face,
                                              pin.FrameType.OP_FRAME))
        self.model, self.data = model, model.createData()
        self.lower, self.upper = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
        self._pin = pin

    def forward(self, q) -> np.ndarray:
        """(4, 4) pose of the sponge's face in the base frame."""
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.data.oMf[self.frame].homogeneous.copy()

    def inverse(self, target: np.ndarray, guesses, tolerance=(1e-4, 1e-3), iterations: int = 300,
                damping: float = 1e-6) -> np.ndarray | None:
        """Joint angles within the limits that put the sponge's face at ``target`` (4x4), or None.

        Damped least squares from each guess in turn (the first that converges wins); joints are
        kept inside their limits at every step.
        """
        pin = self._pin
        goal = pin.SE3(np.asarray(target[:3, :3], dtype=float), np.asarray(target[:3, 3], dtype=float))
        for guess in guesses:
            q = np.clip(np.asarray(guess, dtype=float), self.lower, self.upper)
            for _ in range(iterations):
                pin.framesForwardKinematics(self.model, self.data, q)
                offset = self.data.oMf[self.frame].actInv(goal)
                error = pin.log(offset).vector
                if np.linalg.norm(error[:3]) < tolerance[0] and np.linalg.norm(error[3:]) < tolerance[1]:
                    return q
                jacobian = pin.computeFrameJacobian(self.model, self.data, q, self.frame, pin.LOCAL)
                jacobian = pin.Jlog6(offset) @ jacobian
                step = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + damping * np.eye(6), error)
                q = np.clip(pin.integrate(self.model, q, step), self.lower, self.upper)
        return None

    def guesses(self, previous=None, restarts: int = 6, seed: int = 0):
        """Start points for the IK: the previous solution, the ready pose, then seeded random ones."""
        if previous is not None:
            yield previous
        yield READY
        rng = np.random.default_rng(seed)
        for _ in range(restarts):
            yield rng.uniform(self.lower, self.upper)
