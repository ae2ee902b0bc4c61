"""The MuJoCo scene of one press: a fixed dish, and a sponge hanging from a finger on a rail.

The finger slides along world +Z only. To press at any point and yaw, the dish is moved instead of
the tool: it is placed so that the contact point sits under the finger and its normal points up,
with the sponge's long axis along the requested yaw. The model is compiled once per dish and
reused for every press (placing the dish rewrites ``model.body_pos/body_quat``, no recompile).
"""

from __future__ import annotations

import dataclasses
import sys

import mujoco
import numpy as np

from sponge.geometry.convex import convex_parts
from sponge.geometry.dishes import Dish
from sponge.sim.sponge_body import SpongeSpec

# Stiff, critically damped contacts on both sides: MuJoCo mixes the geom's and the flex's
# parameters, and the flex nodes are so light that default contacts let them tunnel.
CONTACT_SOLREF = "0.004 1"
CONTACT_SOLIMP = "0.95 0.9999 0.001"


@dataclasses.dataclass(frozen=True)
class SimSpec:
    """Numerical settings of the physics.

    Attributes:
        timestep: Seconds per step.
        iterations: Newton solver iterations per step.
        tolerance: Solver tolerance.
        rail_damping: Viscous damping of the finger rail (N s/m). The finger is pushed down by a
            constant force equal to the target, so it moves at (target - contact force) / damping and
            comes to rest exactly at the target force: a force controller with nothing to tune.
        finger_mass: kg.
        elastic_damping: Rayleigh-like damping of the sponge material (s).
    """

    timestep: float = 0.004
    solver: str = "Newton"
    iterations: int = 30
    tolerance: float = 1e-6
    rail_damping: float = 30.0
    finger_mass: float = 0.05
    elastic_damping: float = 0.001

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _vector(values) -> str:
    return " ".join(f"{v:.7g}" for v in np.ravel(values))


def scene_xml(parts: list[np.ndarray], sponge: SpongeSpec, sim: SimSpec) -> str:
    """MJCF text of the press scene."""
    meshes, geoms = [], []
    for i, part in enumerate(parts):
        meshes.append(f'<mesh name="part{i}" vertex="{_vector(part)}"/>')
        geoms.append(f'<geom type="mesh" mesh="part{i}" group="1"/>')
    pins = " ".join(f"{ix} {iy} {iz}" for ix, iy, iz in sponge.pinned_grid())
    nx, ny, nz = sponge.count
    return f"""
<mujoco model="sponge_press">
  <compiler autolimits="true"/>
  <option timestep="{sim.timestep}" integrator="discrete" solver="{sim.solver}" iterations="{sim.iterations}"
          tolerance="{sim.tolerance}" gravity="0 0 0"/>
  <default>
    <geom solref="{CONTACT_SOLREF}" solimp="{CONTACT_SOLIMP}" friction="{sponge.friction}"/>
  </default>
  <asset>{"".join(meshes)}</asset>
  <worldbody>
    <body name="dish">{"".join(geoms)}</body>
    <body name="finger">
      <joint name="rail" type="slide" axis="0 0 1" damping="{sim.rail_damping}"/>
      <inertial pos="0 0 0" mass="{sim.finger_mass}" diaginertia="1e-5 1e-5 1e-5"/>
      <flexcomp name="sponge" type="grid" dim="3" count="{nx} {ny} {nz}" spacing="{_vector(sponge.spacing)}"
                pos="0 0 {-sponge.size[2] / 2}" radius="{sponge.radius}" mass="{sponge.mass}">
        <contact solref="{CONTACT_SOLREF}" solimp="{CONTACT_SOLIMP}" friction="{sponge.friction}"
                 selfcollide="none" condim="3"/>
        <elasticity young="{sponge.young}" poisson="{sponge.poisson}" damping="{sim.elastic_damping}"/>
        <pin grid="{pins}"/>
      </flexcomp>
    </body>
  </worldbody>
  <actuator><motor name="push" joint="rail" ctrlrange="-1000 1000"/></actuator>
</mujoco>"""


def _quiet_inertia_warning(message: str) -> None:
    # MuJoCo 4.0 warns on every step that the effective-metric preconditioner of a flex attached
    # to a sliding finger is ill-conditioned. Labels do not change when the solver (Newton/CG), the
    # finger mass (x10) or the timestep (/2) change (see NOTES.md), so the message is only noise;
    # every other warning still reaches stderr.
    if "ill-conditioned" in message or "too close to singular" in message:
        return
    print(f"MuJoCo warning: {message}", file=sys.stderr)


mujoco.set_mju_user_warning(_quiet_inertia_warning)


class PressScene:
    """A compiled press scene for one dish and sponge, reusable across presses.

    Args:
        dish: The rigid target.
        sponge: Sponge specification.
        sim: Numerical settings.
    """

    def __init__(self, dish: Dish, sponge: SpongeSpec = SpongeSpec(), sim: SimSpec = SimSpec()):
        self.dish = dish
        self.sponge = sponge
        self.sim = sim
        self.model = mujoco.MjModel.from_xml_string(scene_xml(convex_parts(dish), sponge, sim))
        self.data = mujoco.MjData(self.model)
        self.dish_body = self.model.body("dish").id
        self.rail_dof = int(self.model.joint("rail").dofadr[0])
        self.rail_qpos = int(self.model.joint("rail").qposadr[0])
        self.flex_id = 0
        self.elem_vertices = self._element_vertices()
        self.boundary = sponge.boundary_triangles()
        # Dense samples of the dish surface with their normals, for finding the start height.
        samples, faces = dish.mesh.sample(20000, return_index=True, seed=0)
        self.surface_points = np.concatenate([samples, dish.mesh.vertices])
        self.surface_normals = np.concatenate([dish.mesh.face_normals[faces], dish.mesh.vertex_normals])

    def _element_vertices(self) -> np.ndarray:
        m = self.model
        dim = int(m.flex_dim[self.flex_id])
        start = int(m.flex_elemdataadr[self.flex_id])
        count = int(m.flex_elemnum[self.flex_id])
        return m.flex_elem[start : start + count * (dim + 1)].reshape(count, dim + 1)

    def place_dish(self, rotation: np.ndarray, translation: np.ndarray) -> None:
        """Put the dish at ``x_sim = rotation @ x_dish + translation``."""
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.asarray(rotation, dtype=float).ravel())
        self.model.body_pos[self.dish_body] = translation
        self.model.body_quat[self.dish_body] = quat

    def snapshot(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What ``restore`` needs to carry on from here: the simulation's state and where the dish stands."""
        kind = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(self.model, kind))
        mujoco.mj_getState(self.model, self.data, state, kind)
        return state, self.model.body_pos[self.dish_body].copy(), self.model.body_quat[self.dish_body].copy()

    def restore(self, snapshot: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
        """Back to a ``snapshot``: the steps from there on are those that would have followed it."""
        state, position, quat = snapshot
        mujoco.mj_setState(self.model, self.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        self.model.body_pos[self.dish_body] = position
        self.model.body_quat[self.dish_body] = quat
        mujoco.mj_forward(self.model, self.data)

    def reset(self, finger_height: float, push_force: float) -> None:
        """Sponge at rest with its top at ``finger_height``, pushed down with ``push_force`` (N)."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.rail_qpos] = finger_height
        self.data.ctrl[0] = -push_force
        mujoco.mj_forward(self.model, self.data)

