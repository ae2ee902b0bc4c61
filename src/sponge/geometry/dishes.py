"""Parametric dish families: bowl, plate, pan and square dish.

Every dish is a thin shell swept around a vertical axis. Its inner surface is given by a
profile ``(d, z)``: the inset ``d`` from the rim outline (0 at the rim, growing inward) and the
height ``z``; below the last profile station lies a flat floor. The rim outline is a rounded
rectangle (a circle when both half sizes equal the corner radius), and the inner surface at inset
``d`` follows the outline inset by ``d``. The outer surface is the inner one offset by the wall
thickness along the profile normal, so the wall has a real thickness everywhere.

Because the shell is built from cells (one per profile segment and angular step), the exact convex
decomposition comes for free: each cell is convex up to the planarity of its faces, and the floor is
one convex slab. The physics collides with exactly the surface the camera sees.

All dishes are Z-up, in metres, with the outer bottom at z = 0 and the axis at x = y = 0.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import trimesh

from sponge.exceptions import InputError

FAMILIES = ("bowl", "plate", "pan", "square")
SAMPLED_FAMILIES = FAMILIES + ("deep_bowl",)  # sample_dish's: deep bowls are bowls drawn from other ranges


@dataclasses.dataclass(frozen=True, eq=False)
class Dish:
    """A rigid target: its closed or open surface mesh and how it was made.

    Attributes:
        name: Short label ("bowl", "plate", a file stem, ...).
        mesh: Surface mesh, Z-up, metres.
        convex_parts: Exact convex decomposition as a tuple of (k, 3) float vertex arrays, or None
            when the parts must be computed (external meshes: see ``sponge.geometry.convex``).
        source: JSON-serialisable description from which the dish can be rebuilt: family and
            parameters (and seed) for procedural dishes, path, hash and up axis for loaded meshes.
    """

    name: str
    mesh: trimesh.Trimesh
    convex_parts: tuple[np.ndarray, ...] | None
    source: dict

    @property
    def mesh_hash(self) -> str:
        """SHA-256 of the vertex and face arrays (identifies cached decompositions)."""
        digest = hashlib.sha256()
        digest.update(np.ascontiguousarray(self.mesh.vertices, dtype=np.float64).tobytes())
        digest.update(np.ascontiguousarray(self.mesh.faces, dtype=np.int64).tobytes())
        return digest.hexdigest()


# --------------------------------------------------------------------------------------------
# Outline: rounded rectangle, intersected with rays from the axis.


def _rounded_rect_radius(theta: np.ndarray, half_x: float, half_y: float, corner: float) -> np.ndarray:
    """Distance from the centre to a rounded rectangle's boundary along directions ``theta``.

    Args:
        theta: (n,) float angles in radians.
        half_x, half_y: Half sizes of the rectangle.
        corner: Corner radius, 0 <= corner <= min(half_x, half_y).

    Returns:
        (n,) float distances.
    """
    direction = np.stack([np.abs(np.cos(theta)), np.abs(np.sin(theta))], axis=1)
    inner = np.array([half_x - corner, half_y - corner])
    lo = np.zeros(len(theta))
    hi = np.full(len(theta), np.hypot(half_x, half_y) + 1e-9)
    # Bisection on the signed distance of the rounded rectangle: robust for every corner radius.
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        q = direction * mid[:, None] - inner
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0) - corner
        hi = np.where(outside > 0, mid, hi)
        lo = np.where(outside > 0, lo, mid)
    return 0.5 * (lo + hi)


def _outline_points(theta, half_x, half_y, corner, inset, min_corner):
    """(n, 2) points of the outline inset by ``inset`` (corner radius shrinks, never below min)."""
    hx, hy = half_x - inset, half_y - inset
    c = float(np.clip(corner - inset, min(min_corner, hx, hy), min(hx, hy)))
    r = _rounded_rect_radius(theta, hx, hy, c)
    return np.stack([r * np.cos(theta), r * np.sin(theta)], axis=1)


# --------------------------------------------------------------------------------------------
# Profiles: polylines with circular fillets, resampled by arc length.


def _filleted_polyline(points: np.ndarray, radii: list[float], samples_per_arc: int = 12) -> np.ndarray:
    """Polyline through ``points`` whose interior corners are rounded with the given radii."""
    out = [points[0]]
    for k in range(1, len(points) - 1):
        a, b, c = points[k - 1], points[k], points[k + 1]
        u, v = (a - b) / np.linalg.norm(a - b), (c - b) / np.linalg.norm(c - b)
        half = 0.5 * np.arccos(np.clip(u @ v, -1.0, 1.0))
        radius = radii[k - 1]
        if radius <= 0 or half > np.pi / 2 - 1e-6:
            out.append(b)
            continue
        offset = radius / np.tan(half)
        offset = min(offset, 0.45 * np.linalg.norm(a - b), 0.45 * np.linalg.norm(c - b))
        radius = offset * np.tan(half)
        start, end = b + u * offset, b + v * offset
        bisector = (u + v) / np.linalg.norm(u + v)
        centre = b + bisector * radius / np.sin(half)
        a0 = np.arctan2(*(start - centre)[::-1])
        a1 = np.arctan2(*(end - centre)[::-1])
        sweep = (a1 - a0 + np.pi) % (2 * np.pi) - np.pi
        angles = a0 + sweep * np.linspace(0, 1, samples_per_arc)
        out.extend(centre + radius * np.stack([np.cos(angles), np.sin(angles)], axis=1))
    out.append(points[-1])
    return np.asarray(out)


def _resample(polyline: np.ndarray, count: int) -> np.ndarray:
    """``count`` points spread evenly by arc length along a polyline (ends kept)."""
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-12])
    polyline = polyline[keep]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(polyline, axis=0), axis=1))])
    t = np.linspace(0.0, s[-1], count)
    return np.stack([np.interp(t, s, polyline[:, 0]), np.interp(t, s, polyline[:, 1])], axis=1)


# --------------------------------------------------------------------------------------------
# The sweep.


def _sweep(
    name: str,
    profile_rz: np.ndarray,
    thickness: float,
    half_x: float,
    half_y: float,
    corner: float,
    source: dict,
    angular_steps: int = 48,
    extra_parts: list[trimesh.Trimesh] = (),
) -> Dish:
    """Build a dish from its inner profile.

    Args:
        profile_rz: (k, 2) float inner profile from the floor edge outward to the rim, as
            (rho, z) with rho = -inset (so rho = 0 at the rim and negative inside), z the height.
            The floor (flat, at the first station's z) fills the outline inside the first station.
        thickness: Wall thickness in metres.
        half_x, half_y, corner: Rim outline.
        extra_parts: Closed convex meshes (e.g. a handle) added to the mesh and the parts.
    """
    # Normal into the material in the profile plane: tangent rotated by -90 degrees.
    tangent = np.gradient(profile_rz, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    tangent[0] = [1.0, 0.0]  # the floor edge joins a flat floor
    normal = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)
    outer_rz = profile_rz + thickness * normal

    theta = np.linspace(0.0, 2 * np.pi, angular_steps, endpoint=False)
    floor_inset = -profile_rz[0, 0]
    min_corner = max(0.3 * (min(half_x, half_y) - floor_inset), 1e-3)

    def ring(rho, z):
        xy = _outline_points(theta, half_x, half_y, corner, -rho, min_corner)
        return np.column_stack([xy, np.full(len(theta), z)])

    inner = np.stack([ring(r, z) for r, z in profile_rz])  # (k, a, 3)
    outer = np.stack([ring(r, z) for r, z in outer_rz])
    k_count, a_count = inner.shape[:2]

    # Vertices: inner rings, outer rings, inner floor centre, outer floor centre.
    vertices = np.concatenate(
        [inner.reshape(-1, 3), outer.reshape(-1, 3), [[0, 0, profile_rz[0, 1]]], [[0, 0, outer_rz[0, 1]]]]
    )
    n_ring = k_count * a_count
    inner_id = lambda k, a: k * a_count + a % a_count  # noqa: E731
    outer_id = lambda k, a: n_ring + k * a_count + a % a_count  # noqa: E731
    centre_in, centre_out = 2 * n_ring, 2 * n_ring + 1
    faces = []
    for a in range(a_count):
        faces.append([centre_in, inner_id(0, a), inner_id(0, a + 1)])
        faces.append([centre_out, outer_id(0, a + 1), outer_id(0, a)])
        for k in range(k_count - 1):
            faces.append([inner_id(k, a), inner_id(k + 1, a), inner_id(k + 1, a + 1)])
            faces.append([inner_id(k, a), inner_id(k + 1, a + 1), inner_id(k, a + 1)])
            faces.append([outer_id(k, a), outer_id(k + 1, a + 1), outer_id(k + 1, a)])
            faces.append([outer_id(k, a), outer_id(k, a + 1), outer_id(k + 1, a + 1)])
        top = k_count - 1
        faces.append([inner_id(top, a), outer_id(top, a), outer_id(top, a + 1)])
        faces.append([inner_id(top, a), outer_id(top, a + 1), inner_id(top, a + 1)])
    mesh = trimesh.Trimesh(vertices, np.asarray(faces), process=True)
    mesh.fix_normals()

    parts = [np.concatenate([inner[0], outer[0]])]  # the floor slab
    for k in range(k_count - 1):
        for a in range(a_count):
            b = (a + 1) % a_count
            parts.append(np.stack([inner[k, a], inner[k, b], inner[k + 1, a], inner[k + 1, b],
                                   outer[k, a], outer[k, b], outer[k + 1, a], outer[k + 1, b]]))
    for extra in extra_parts:
        mesh = trimesh.util.concatenate([mesh, extra])
        parts.append(np.asarray(extra.vertices))
    return Dish(name=name, mesh=mesh, convex_parts=tuple(parts), source=source)


# --------------------------------------------------------------------------------------------
# The families. Defaults are the built-in dishes.


def bowl(
    rim_radius: float = 0.08,
    depth: float = 0.05,
    bottom_radius: float = 0.03,
    wall_exponent: float = 2.0,
    thickness: float = 0.004,
    stations: int = 18,
) -> Dish:
    """A round bowl whose inner wall rises as ``depth * u**wall_exponent`` from a flat bottom.

    Args:
        rim_radius: Inner radius at the rim (m).
        depth: Inner depth from the rim to the bottom (m).
        bottom_radius: Radius of the flat bottom (m).
        wall_exponent: Wall profile: 1 is a cone, 2 a parabola-like wall, 3 a deep flat-bottomed bowl.
        thickness: Wall thickness (m).
    """
    _check_positive(rim_radius=rim_radius, depth=depth, bottom_radius=bottom_radius, thickness=thickness)
    if bottom_radius >= rim_radius:
        raise InputError(f"bowl bottom_radius {bottom_radius} must be smaller than rim_radius {rim_radius}")
    u = np.linspace(0.0, 1.0, 400)
    rho = bottom_radius + u * (rim_radius - bottom_radius) - rim_radius
    z = thickness + depth * u**wall_exponent
    profile = _resample(np.stack([rho, z], axis=1), stations)
    params = dict(rim_radius=rim_radius, depth=depth, bottom_radius=bottom_radius,
                  wall_exponent=wall_exponent, thickness=thickness)
    return _sweep("bowl", profile, thickness, rim_radius, rim_radius, rim_radius,
                  {"family": "bowl", "params": params})


def plate(
    radius: float = 0.13,
    rim_height: float = 0.022,
    rim_width: float = 0.035,
    floor_radius: float = 0.075,
    thickness: float = 0.004,
    stations: int = 18,
) -> Dish:
    """A round plate: flat floor, a curved well wall, and a gently rising rim of given width."""
    _check_positive(radius=radius, rim_height=rim_height, rim_width=rim_width,
                    floor_radius=floor_radius, thickness=thickness)
    if floor_radius + rim_width >= radius:
        raise InputError("plate floor_radius + rim_width must be smaller than radius")
    corners = np.array([
        [-radius, thickness],
        [floor_radius - radius, thickness],
        [-rim_width, thickness + 0.75 * rim_height],
        [0.0, thickness + rim_height],
    ])
    fillet = 0.5 * min(rim_width, radius - rim_width - floor_radius)
    # Drop the floor's straight run: the profile starts where the first fillet leaves the floor.
    profile = _resample(_filleted_polyline(corners, [fillet, fillet])[1:], stations)
    params = dict(radius=radius, rim_height=rim_height, rim_width=rim_width,
                  floor_radius=floor_radius, thickness=thickness)
    return _sweep("plate", profile, thickness, radius, radius, radius, {"family": "plate", "params": params})


def pan(
    radius: float = 0.12,
    depth: float = 0.045,
    wall_angle_deg: float = 12.0,
    fillet: float = 0.015,
    handle_length: float = 0.14,
    thickness: float = 0.004,
    stations: int = 16,
) -> Dish:
    """A skillet: flat bottom, a steep wall tilted outward by ``wall_angle_deg``, and a handle.

    ``handle_length = 0`` gives a pan without handle.
    """
    _check_positive(radius=radius, depth=depth, thickness=thickness)
    run = depth * np.tan(np.radians(wall_angle_deg))
    corners = np.array([[-radius, thickness], [-run, thickness], [0.0, thickness + depth]])
    profile = _resample(_filleted_polyline(corners, [fillet])[1:], stations)
    extras = []
    if handle_length > 0:
        handle = trimesh.creation.box(extents=[handle_length + 0.01, 0.025, 0.012])
        handle.apply_translation([radius + thickness + handle_length / 2 - 0.005, 0.0, thickness + depth - 0.01])
        extras.append(handle)
    params = dict(radius=radius, depth=depth, wall_angle_deg=wall_angle_deg, fillet=fillet,
                  handle_length=handle_length, thickness=thickness)
    return _sweep("pan", profile, thickness, radius, radius, radius, {"family": "pan", "params": params},
                  extra_parts=extras)


def square_dish(
    half_x: float = 0.11,
    half_y: float = 0.085,
    depth: float = 0.04,
    corner_radius: float = 0.03,
    wall_angle_deg: float = 15.0,
    fillet: float = 0.012,
    thickness: float = 0.005,
    stations: int = 14,
) -> Dish:
    """A square or rectangular baking dish with rounded corners and a filleted floor edge."""
    _check_positive(half_x=half_x, half_y=half_y, depth=depth, thickness=thickness)
    if corner_radius > min(half_x, half_y):
        raise InputError("square dish corner_radius must not exceed the smaller half size")
    run = depth * np.tan(np.radians(wall_angle_deg))
    corners = np.array([[-0.9 * min(half_x, half_y), thickness], [-run, thickness], [0.0, thickness + depth]])
    profile = _resample(_filleted_polyline(corners, [fillet])[1:], stations)
    params = dict(half_x=half_x, half_y=half_y, depth=depth, corner_radius=corner_radius,
                  wall_angle_deg=wall_angle_deg, fillet=fillet, thickness=thickness)
    return _sweep("square", profile, thickness, half_x, half_y, corner_radius,
                  {"family": "square", "params": params}, angular_steps=64)


_BUILDERS = {"bowl": bowl, "plate": plate, "pan": pan, "square": square_dish}


def make_dish(family: str, **params) -> Dish:
    """Build a member of a family by name with the given parameters (defaults otherwise)."""
    if family not in _BUILDERS:
        raise InputError(f"unknown dish family {family!r}; choose one of {', '.join(FAMILIES)} or give a mesh path")
    return _BUILDERS[family](**params)


def sample_dish(family: str, seed: int) -> Dish:
    """A random member of a family, reproducible from ``seed``.

    The ranges cover everyday kitchenware: bowls 12-20 cm across, plates 20-30 cm, pans 18-28 cm,
    baking dishes 16-30 cm long.
    """
    rng = np.random.default_rng(seed)
    u = rng.uniform
    built = family
    if family == "bowl":
        rim = u(0.06, 0.10)
        params = dict(rim_radius=rim, depth=u(0.35, 0.7) * rim, bottom_radius=u(0.2, 0.5) * rim,
                      wall_exponent=u(1.4, 3.0), thickness=u(0.003, 0.006))
    elif family == "deep_bowl":  # wide flat floors, steep near-conical thin walls: cereal bowls, the YCB bowl
        built, rim = "bowl", u(0.065, 0.095)
        params = dict(rim_radius=rim, depth=u(0.55, 0.75) * rim, bottom_radius=u(0.5, 0.65) * rim,
                      wall_exponent=u(1.0, 1.8), thickness=u(0.002, 0.004))
    elif family == "plate":
        radius = u(0.10, 0.15)
        params = dict(radius=radius, rim_height=u(0.012, 0.03), rim_width=u(0.15, 0.25) * radius,
                      floor_radius=u(0.45, 0.6) * radius, thickness=u(0.003, 0.006))
    elif family == "pan":
        params = dict(radius=u(0.09, 0.14), depth=u(0.03, 0.06), wall_angle_deg=u(5.0, 25.0),
                      fillet=u(0.008, 0.02), handle_length=float(rng.choice([0.0, u(0.10, 0.18)])),
                      thickness=u(0.003, 0.006))
    elif family == "square":
        hx = u(0.08, 0.15)
        hy = u(0.6, 1.0) * hx
        params = dict(half_x=hx, half_y=hy, depth=u(0.03, 0.06), corner_radius=u(0.15, 0.5) * hy,
                      wall_angle_deg=u(5.0, 25.0), fillet=u(0.008, 0.018), thickness=u(0.004, 0.007))
    else:
        raise InputError(f"unknown dish family {family!r}; choose one of {', '.join(SAMPLED_FAMILIES)}")
    params = {k: float(v) for k, v in params.items()}
    dish = make_dish(built, **params)
    source = dict(dish.source, seed=int(seed))
    return dataclasses.replace(dish, source=source)


def dish_from_source(source: dict) -> Dish:
    """Rebuild a dish from its ``source`` record (procedural or loaded, and placed if it was)."""
    if "family" in source:
        dish = make_dish(source["family"], **source["params"])
        dish = dataclasses.replace(dish, source={k: v for k, v in source.items() if k != "placement"})
    else:
        from sponge.geometry.mesh_io import load_dish

        dish = load_dish(source["path"], up_axis=source.get("up_axis", "z"))
    if "stretch" in source:
        dish = stretch_dish(dish, source["stretch"])
    if "placement" in source:
        dish = place_dish(dish, source["placement"]["yaw_deg"], source["placement"]["translation"])
    return dish


def placement_transform(yaw_deg: float, translation) -> tuple[np.ndarray, np.ndarray]:
    """(rotation, translation) of a placement: a turn about the vertical, then a shift."""
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.asarray(translation, dtype=float)


def place_dish(dish: Dish, yaw_deg: float, translation) -> Dish:
    """The dish turned by ``yaw_deg`` about the vertical and shifted by ``translation`` (m).

    The placement is recorded in ``source`` so that the placed dish can be rebuilt exactly.
    """
    rotation, shift = placement_transform(yaw_deg, translation)
    mesh = trimesh.Trimesh(dish.mesh.vertices @ rotation.T + shift, dish.mesh.faces, process=False)
    parts = None if dish.convex_parts is None else tuple(p @ rotation.T + shift for p in dish.convex_parts)
    placement = {"yaw_deg": float(yaw_deg), "translation": [float(v) for v in shift]}
    return Dish(dish.name, mesh, parts, dict(dish.source, placement=placement))


def stretch_dish(dish: Dish, factors) -> Dish:
    """The dish scaled by ``factors`` (x, y, z) about its axis and its bottom: a new dish of the same make.

    The axis is the centre of the dish's footprint, the bottom its lowest point. Scaling keeps
    convex parts convex, so a procedural dish keeps its exact decomposition. Recorded in ``source``.
    """
    factors = np.asarray(factors, dtype=float)
    if factors.shape != (3,) or not np.all(np.isfinite(factors)) or np.any(factors <= 0):
        raise InputError(f"stretch factors must be three positive numbers (x, y, z), got {factors.tolist()}")
    low, high = dish.mesh.bounds
    pivot = np.array([(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, low[2]])
    scale = lambda v: (np.asarray(v) - pivot) * factors + pivot  # noqa: E731
    mesh = trimesh.Trimesh(scale(dish.mesh.vertices), dish.mesh.faces, process=False)
    parts = None if dish.convex_parts is None else tuple(scale(p) for p in dish.convex_parts)
    return Dish(dish.name, mesh, parts, dict(dish.source, stretch=[float(f) for f in factors]))


def sample_stretch(seed: int) -> list[float]:
    """Random stretch factors, reproducible from ``seed``: 0.85-1.2x across (up to 8% out of round), 0.7-1.4x in height."""
    rng = np.random.default_rng(seed)
    across, round_off, height = rng.uniform(0.85, 1.2), rng.uniform(0.92, 1.08), rng.uniform(0.7, 1.4)
    return [float(across * round_off), float(across / round_off), float(height)]


def _check_positive(**values):
    for key, value in values.items():
        if not np.isfinite(value) or value <= 0:
            raise InputError(f"dish parameter {key} must be a positive number of metres, got {value}")
