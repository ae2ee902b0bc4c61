"""One force-controlled press of the sponge on a dish, and its ground-truth contact map."""

from __future__ import annotations

import dataclasses
import time

import mujoco
import numpy as np

from sponge.exceptions import InputError
from sponge.perception.camera import PointCloud
from sponge.sim.frames import tool_rotation
from sponge.sim.labels import LabelRule, contact_map
from sponge.sim.scene import PressScene


@dataclasses.dataclass(frozen=True)
class PressSpec:
    """How a press is run and judged.

    Attributes:
        force: Target net force (N).
        force_tolerance: Converged when |force - target| is below this fraction of the target ...
        settle_speed: ... and the finger moves slower than this (m/s) ...
        settle_time: ... for this long (s).
        contact_force: Contact is made when the net force exceeds this (N; half the target if lower).
        clearance: Start gap between the sponge and the highest surface under it (m).
        start_reach: A press whose free start lies higher than this above its point is blocked (m).
        approach_timeout: Seconds allowed to make contact.
        max_time: Simulated seconds allowed for the whole press.
        max_penetration: A press that sinks deeper than this into the dish fails (m).
        max_node_speed: A press in which any node moves faster than this is unstable (m/s).
    """

    force: float = 5.0
    force_tolerance: float = 0.1
    settle_speed: float = 0.002
    settle_time: float = 0.06
    contact_force: float = 1.0
    clearance: float = 0.003
    start_reach: float = 0.08
    approach_timeout: float = 1.0
    max_time: float = 2.5
    max_penetration: float = 0.003
    max_node_speed: float = 5.0

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True, eq=False)
class PressResult:
    """Outcome of one press. Positions are in the dish frame unless named ``_tool``.

    Attributes:
        converged: The net force settled at the target; only converged presses become labels.
        failure: Why it failed ("" when converged).
        index, yaw: The contact point (cloud index) and yaw (radians) that were asked for.
        target_force, net_force: N.
        node_positions: (n, 3) float deformed nodes.
        node_forces: (n, 3) float contact force on each node (N), dish frame.
        max_penetration: m.
        sim_time, wall_time: s.
        steps: Simulation steps.
        contact: (N,) bool contact map over the cloud (all False when not converged).
        tool_rotation: (3, 3) tool axes in the dish frame.
        tool_position: (3,) the finger's final position (m).
    """

    converged: bool
    failure: str
    index: int
    yaw: float
    target_force: float
    net_force: float
    node_positions: np.ndarray
    node_forces: np.ndarray
    max_penetration: float
    sim_time: float
    wall_time: float
    steps: int
    contact: np.ndarray
    tool_rotation: np.ndarray
    tool_position: np.ndarray

    def contact_area(self, cloud: PointCloud) -> float:
        """Area of the labelled patch (m^2), from the cloud's area per point."""
        return float(self.contact.sum() * cloud.point_area)

    def summary(self, cloud: PointCloud) -> dict:
        return {
            "converged": bool(self.converged),
            "failure": self.failure,
            "index": int(self.index),
            "yaw_deg": float(np.degrees(self.yaw)),
            "target_force": self.target_force,
            "net_force": round(self.net_force, 4),
            "contact_points": int(self.contact.sum()),
            "contact_area_cm2": round(self.contact_area(cloud) * 1e4, 3),
            "max_penetration_mm": round(self.max_penetration * 1e3, 3),
            "sim_time_s": round(self.sim_time, 4),
            "wall_time_s": round(self.wall_time, 3),
            "steps": int(self.steps),
        }


def node_contact_forces(scene: PressScene) -> tuple[np.ndarray, float]:
    """Contact force on every flex node (world frame, N), and the deepest penetration (m).

    Each contact's force is split over the corners of the flex element it touches by the
    barycentric weights of the contact point, as MuJoCo itself distributes it.
    """
    m, d = scene.model, scene.data
    nodes = d.flexvert_xpos
    forces = np.zeros_like(nodes)
    penetration = 0.0
    wrench = np.zeros(6)
    for i in range(d.ncon):
        con = d.contact[i]
        side = 1 if con.flex[1] == scene.flex_id else 0 if con.flex[0] == scene.flex_id else -1
        if side < 0:
            continue
        penetration = max(penetration, -float(con.dist))
        mujoco.mj_contactForce(m, d, i, wrench)
        world = con.frame.reshape(3, 3).T @ wrench[:3]  # force of side 0 on side 1
        if side == 0:
            world = -world
        if con.vert[side] >= 0:
            forces[con.vert[side]] += world
            continue
        corners = scene.elem_vertices[con.elem[side]]
        forces[corners] += world * _barycentric(nodes[corners], con.pos)[:, None]
    return forces, penetration


def _barycentric(corners: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Clipped, normalised barycentric weights of ``point`` in a simplex (k corners)."""
    basis = (corners[1:] - corners[0]).T
    coords, *_ = np.linalg.lstsq(basis, point - corners[0], rcond=None)
    weights = np.clip(np.concatenate([[1 - coords.sum()], coords]), 0, None)
    total = weights.sum()
    return weights / total if total > 0 else np.full(len(corners), 1 / len(corners))


def start_height(scene: PressScene, rotation: np.ndarray, translation: np.ndarray, spec: PressSpec) -> float | None:
    """Height of the sponge's bottom face at the start, or None when there is no free start in reach.

    The start is the first collision-free slot above the contact point (see ``free_start``), found
    among the dish's surface samples moved into the press frame.
    """
    return free_start(scene.surface_points @ rotation.T + translation, scene.sponge.size, spec)


def blocked_from_above(scene: PressScene, cloud: PointCloud, index: int, yaw: float,
                       spec: PressSpec = PressSpec()) -> bool:
    """Whether a press at cloud point ``index`` and ``yaw`` has no free start (``press`` would fail
    "blocked"), found without touching the scene's state (a settled press stays settled)."""
    _, dish_rotation, dish_translation = press_frame(cloud.points[index], cloud.normals[index], yaw)
    return start_height(scene, dish_rotation, dish_translation, spec) is None


def footprint_half_extents(sponge_size) -> np.ndarray:
    """Half length and half width of the patch under the sponge that ``free_start`` clears (1 mm margin)."""
    return np.asarray(sponge_size[:2]) / 2 + 0.001


def free_start(points: np.ndarray, sponge_size, spec: PressSpec = PressSpec()) -> float | None:
    """First collision-free height for the sponge's bottom face above the origin, or None.

    ``points`` are surface points in the press frame (contact point at the origin, its normal along
    +Z). Climbing from the contact point, the sponge's box (footprint x thickness + clearance) is
    raised above every surface point inside it until none is left. Surfaces that rise under the
    footprint (a bowl's wall at the sponge's ends, a rim) are cleared; a surface beyond a free gap
    (the far wall's outer side, which faces the sponge high above it) is not, so the press starts
    near its point, as a robot's would. Works on a camera cloud as well as on mesh samples, which
    makes it the planner's cheap feasibility test.
    """
    half = footprint_half_extents(sponge_size)
    heights = points[np.all(np.abs(points[:, :2]) <= half, axis=1), 2]
    box = spec.clearance + sponge_size[2]
    height = 0.0
    while height <= spec.start_reach:
        inside = heights[(heights > height) & (heights < height + box)]
        if len(inside) == 0:
            return height
        height = float(inside.max())
    return None


def press(
    scene: PressScene,
    cloud: PointCloud,
    index: int,
    yaw: float,
    spec: PressSpec = PressSpec(),
    rule: LabelRule = LabelRule(),
) -> PressResult:
    """Press the sponge on cloud point ``index`` along its normal, turned by ``yaw`` radians.

    The finger starts just above the surface under the sponge, is pushed down with the target force
    through a damped rail (so it approaches, makes contact and settles at the target on its own),
    and the press ends when the force has settled, or fails on timeout, instability or excessive
    penetration. Failed presses carry an empty contact map.
    """
    if not 0 <= index < len(cloud):
        raise InputError(f"contact index {index} is off the cloud; use 0..{len(cloud) - 1}")
    if not np.isfinite(yaw):
        raise InputError(f"yaw must be a finite angle, got {yaw}")
    if not (np.isfinite(spec.force) and spec.force > 0):
        raise InputError(f"press force must be a positive number of newtons, got {spec.force}")
    began = time.perf_counter()
    _, dish_rotation, dish_translation = press_frame(cloud.points[index], cloud.normals[index], yaw)
    scene.place_dish(dish_rotation, dish_translation)
    bottom0 = start_height(scene, dish_rotation, dish_translation, spec)
    scene.reset(spec.clearance + scene.sponge.size[2] + (bottom0 or 0.0), spec.force)
    if bottom0 is None:
        failure, net, step = "blocked: no collision-free start for the sponge within reach of this point", 0.0, 0
    else:
        failure, net, step = settle(scene, spec)
    return finish(scene, cloud, index, yaw, spec, rule, failure, net, step, time.perf_counter() - began)


def press_frame(point, normal, yaw: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tool rotation at a press, and the dish -> press frame transform (point to the origin, normal to +Z)."""
    rotation = tool_rotation(normal, yaw)
    dish_rotation = rotation.T
    return rotation, dish_rotation, -dish_rotation @ np.asarray(point)


def settle(scene: PressScene, spec: PressSpec, touched: bool = False) -> tuple[str, float, int]:
    """Step until the force settles at the target, or fail. Returns (failure or "", net force, steps).

    ``touched``: the sponge is already in contact (a slide arriving at its next waypoint).
    """
    m, d = scene.model, scene.data
    dt = m.opt.timestep
    settle_steps = int(np.ceil(spec.settle_time / dt))
    calm, net, step = 0, 0.0, 0
    failure = "timeout: the force did not settle at the target"
    for step in range(1, int(np.ceil(spec.max_time / dt)) + 1):
        mujoco.mj_step(m, d)
        net = float(d.qfrc_constraint[scene.rail_dof])
        failure_now = unstable(scene, spec)
        if failure_now:
            return failure_now, net, step
        touched = touched or net > min(spec.contact_force, 0.5 * spec.force)
        if not touched and step * dt > spec.approach_timeout:
            return "no contact: the sponge did not reach the surface in time", net, step
        settled = abs(net - spec.force) < spec.force_tolerance * spec.force
        slow = abs(d.qvel[scene.rail_dof]) < spec.settle_speed
        calm = calm + 1 if (touched and settled and slow) else 0
        if calm >= settle_steps:
            return "", net, step
    return failure, net, step


def unstable(scene: PressScene, spec: PressSpec) -> str:
    """Why the simulation state is unusable ("" when it is fine)."""
    d = scene.data
    if not np.isfinite(d.qfrc_constraint[scene.rail_dof]) or not np.all(np.isfinite(d.qvel)):
        return "unstable: the simulation diverged"
    if np.abs(d.qvel).max() > spec.max_node_speed:
        return "unstable: nodes moved faster than the speed limit"
    return ""


def current_contact(scene: PressScene, cloud: PointCloud, dish_rotation, dish_translation,
                    rule: LabelRule) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Contact map of the sponge's present state on ``cloud``, with nodes and forces in the dish frame."""
    forces_sim, penetration = node_contact_forces(scene)
    nodes = (scene.data.flexvert_xpos - dish_translation) @ dish_rotation
    forces = forces_sim @ dish_rotation
    labels = contact_map(cloud.points, nodes, forces, scene.boundary, scene.sponge.radius, rule)
    return labels, nodes, forces, penetration


def finish(scene: PressScene, cloud: PointCloud, index: int, yaw: float, spec: PressSpec, rule: LabelRule,
           failure: str, net: float, step: int, wall_time: float) -> PressResult:
    """The result of a press that has settled (or failed) at (index, yaw): labels only when converged."""
    rotation, dish_rotation, dish_translation = press_frame(cloud.points[index], cloud.normals[index], yaw)
    labels, nodes, forces, penetration = current_contact(scene, cloud, dish_rotation, dish_translation, rule)
    if not failure and penetration > spec.max_penetration:
        failure = f"penetration {penetration * 1e3:.2f} mm exceeds the {spec.max_penetration * 1e3:.1f} mm limit"
    converged = failure == ""
    if not converged:
        labels = np.zeros(len(cloud), dtype=bool)
    finger = np.array([0.0, 0.0, float(scene.data.qpos[scene.rail_qpos])])
    return PressResult(
        converged=converged,
        failure=failure,
        index=int(index),
        yaw=float(yaw),
        target_force=float(spec.force),
        net_force=net,
        node_positions=nodes,
        node_forces=forces,
        max_penetration=penetration,
        sim_time=step * scene.model.opt.timestep,
        wall_time=wall_time,
        steps=step,
        contact=labels,
        tool_rotation=rotation,
        tool_position=(finger - dish_translation) @ dish_rotation,
    )
