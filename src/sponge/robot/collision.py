"""Does the arm hit the dish or the table? Its URDF's collision geometry against both (pinocchio, coal).

The dish is its mesh where the plan can rebuild it (a built-in dish or a mesh file still in place),
otherwise the plan's cloud as a surface: triangulated as its camera saw it, triangles longer than a
few point spacings dropped (they would bridge a silhouette to what lies behind it). The table is
a slab under the dish's lowest point (a scan's table frame: z = 0) that reaches ``TABLE_MARGIN``
beyond the dish's footprint: the part of the table a tool working on the dish can hit, not the part
the robot may stand on. The sponge itself is not in the URDF: it is meant to touch the dish, and the
arm's parts inside its box (fingertips gripping it) meet the dish only through it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import Delaunay

from sponge.exceptions import InputError
from sponge.robot.arm import Arm
from sponge.sim.sponge_body import SpongeSpec

CLEARANCE = 0.005  # m the arm keeps from the dish and the table by default: for the object pose's error
TABLE_MARGIN = 0.15  # m of table around the dish's footprint
TABLE_THICKNESS = 0.05
# A joint-space move is checked at configurations this close (no joint turns more, the sponge's face
# moves no farther between them): finer than a dish's 2-4 mm wall is thick where the tool moves most.
MAX_STEP_RAD = 0.02
MAX_STEP_M = 0.004


@dataclasses.dataclass(frozen=True)
class Obstacles:
    """What the arm must not hit, in the plan's frame.

    Attributes:
        vertices, faces: The dish's surface.
        table_height: Where the table's top lies (z, m).
        dish_from: "mesh" or "cloud".
    """

    vertices: np.ndarray
    faces: np.ndarray
    table_height: float
    dish_from: str

    @property
    def footprint(self) -> tuple[np.ndarray, np.ndarray]:
        """The (x, y) low and high corners of the dish's extent on the table."""
        return self.vertices[:, :2].min(axis=0), self.vertices[:, :2].max(axis=0)


@dataclasses.dataclass(frozen=True)
class Contact:
    """Where the arm comes too near: the link, what it meets and how far apart they are (m; 0 or less: touching)."""

    link: str
    obstacle: str
    distance: float


def plan_obstacles(record: dict) -> Obstacles:
    """The dish and table of a plan record (see the module docstring)."""
    from sponge.check.execute import dish_for_plan

    source = record["dish"]["source"]
    mesh = None
    if "cloud_path" not in source:
        try:
            mesh = dish_for_plan(record).mesh
        except InputError:  # the mesh moved or changed: the cloud still says where the surface is
            pass
    return dish_obstacles(np.asarray(record["cloud"]["points"], dtype=float),
                          np.asarray(record["cloud"]["camera_position"], dtype=float), mesh, "scan_to_dish" in source)


def dish_obstacles(points: np.ndarray, camera_position, mesh=None, scan: bool = False) -> Obstacles:
    """The dish (its ``mesh``, else the cloud's ``points`` as a surface) and the table under it (a ``scan``'s
    table frame: z = 0; else the dish's lowest point)."""
    if mesh is not None:
        vertices, faces, dish_from = np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64), "mesh"
        table = float(vertices[:, 2].min())
    else:
        vertices, dish_from = np.asarray(points, dtype=float), "cloud"
        faces = cloud_surface(vertices, np.asarray(camera_position, dtype=float))
        table = 0.0 if scan else float(vertices[:, 2].min())
    return Obstacles(vertices, faces, table, dish_from)


def cloud_surface(points: np.ndarray, camera_position: np.ndarray) -> np.ndarray:
    """(F, 3) triangles over a cloud as its camera saw it: a Delaunay triangulation of the points' view
    directions, less triangles with a side over four times the median side."""
    rays = points - camera_position
    axis = rays.mean(axis=0) / np.linalg.norm(rays.mean(axis=0))
    u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    depth = rays @ axis
    triangles = Delaunay(np.stack([rays @ u / depth, rays @ v / depth], axis=1)).simplices
    sides = np.max([np.linalg.norm(points[triangles[:, a]] - points[triangles[:, b]], axis=1)
                    for a, b in ((0, 1), (1, 2), (2, 0))], axis=0)
    return triangles[sides < 4 * np.median(sides)].astype(np.int64)


class CollisionChecker:
    """The arm's collision geometry against a plan's dish and table, with the object at ``object_pose``.

    Args:
        clearance: How near (m) the arm may come to either before it counts as a collision.
        sponge_size: (length, width, thickness) of the sponge on the arm's tool (m).
    """

    def __init__(self, arm: Arm, obstacles: Obstacles, object_pose: np.ndarray, clearance: float = CLEARANCE,
                 sponge_size=SpongeSpec().size):
        import coal
        import pinocchio as pin

        self.arm, self.obstacles, self.clearance, self._pin = arm, obstacles, clearance, pin
        self.sponge_size = tuple(float(v) for v in sponge_size)
        geometry = arm.collision_geometry()
        moving = [g for g in range(geometry.ngeoms) if geometry.geometryObjects[g].parentJoint != 0]
        dish = coal.BVHModelOBBRSS()
        dish.beginModel(len(obstacles.faces), len(obstacles.vertices))
        dish.addVertices(np.asarray(obstacles.vertices, dtype=float))
        dish.addTriangles(np.asarray(obstacles.faces, dtype=np.int64))
        dish.endModel()
        (low, high), top = obstacles.footprint, obstacles.table_height
        size = np.append(np.asarray(high) - np.asarray(low) + 2 * TABLE_MARGIN, TABLE_THICKNESS)
        slab = np.eye(4)
        slab[:3, 3] = [*(np.asarray(low) + np.asarray(high)) / 2, top - TABLE_THICKNESS / 2]
        pose = np.asarray(object_pose, dtype=float)
        placed = [("dish", pose, dish), ("table", pose @ slab, coal.Box(*size))]
        targets = [geometry.addGeometryObject(pin.GeometryObject(name, 0, pin.SE3(m[:3, :3], m[:3, 3]), shape))
                   for name, m, shape in placed]
        for g in moving:
            for target in targets:
                geometry.addCollisionPair(pin.CollisionPair(g, target))
        self.geometry, self.geometry_data = geometry, pin.GeometryData(geometry)
        for request in self.geometry_data.collisionRequests:
            request.security_margin = clearance
        self.data = arm.model.createData()
        self.links = len(moving)

    def collision(self, q) -> Contact | None:
        """Where the arm at joint angles ``q`` comes within the clearance of the dish or the table (None: clear)."""
        q = np.asarray(q, dtype=float)
        if not self.links or not self._pin.computeCollisions(self.arm.model, self.data, self.geometry,
                                                             self.geometry_data, q, True):
            return None
        near = self.nearest(q)
        return near if near.distance < self.clearance else None

    def nearest(self, q) -> Contact | None:
        """The arm's nearest approach to the dish or the table at ``q`` (None: no collision geometry).

        Not counted: the parts of the arm inside the sponge's box (a hand's fingertips that grip the
        sponge by its top reach 9 mm into it): the sponge lies between them and what it presses, so
        near the dish they only squeeze it.
        """
        if not self.links:
            return None
        pin, data = self._pin, self.data
        pin.computeDistances(self.arm.model, data, self.geometry, self.geometry_data, np.asarray(q, float))
        pin.updateFramePlacement(self.arm.model, data, self.arm.frame)
        face = data.oMf[self.arm.frame]
        best = None
        for pair, result in zip(self.geometry.collisionPairs, self.geometry_data.distanceResults):
            if best is not None and result.min_distance >= best.distance:
                continue
            if self._in_sponge(face.actInv(np.asarray(result.getNearestPoint1()))):
                continue
            names = [self.geometry.geometryObjects[i].name for i in (pair.first, pair.second)]
            best = Contact(_link_name(names[0]), names[1], float(result.min_distance))
        return best or Contact("", "", float("inf"))

    def _in_sponge(self, point) -> bool:
        """Whether a point in the sponge face's frame (z toward the dish) lies inside the sponge's box."""
        length, width, thickness = self.sponge_size
        return abs(point[0]) < length / 2 and abs(point[1]) < width / 2 and -thickness <= point[2] <= 1e-9

    def along(self, configurations) -> Contact | None:
        """The first collision along joint-space straight lines through ``configurations`` (None: clear)."""
        path = [np.asarray(q, dtype=float) for q in configurations]
        for a, b in zip(path, path[1:] + [None]):
            steps = 1
            if b is not None:
                travel = np.linalg.norm(self.arm.forward(b)[:3, 3] - self.arm.forward(a)[:3, 3])
                steps = max(1, int(np.ceil(max(np.abs(b - a).max() / MAX_STEP_RAD, travel / MAX_STEP_M))))
            for t in np.arange(steps) / steps:
                contact = self.collision(a if b is None else a + t * (b - a))
                if contact is not None:
                    return contact
        return None


def _link_name(geometry_name: str) -> str:
    """pinocchio names a link's collision shapes LINK_0, LINK_1, ...: the link."""
    head, _, tail = geometry_name.rpartition("_")
    return head if tail.isdigit() and head else geometry_name
