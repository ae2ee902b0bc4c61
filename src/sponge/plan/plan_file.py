"""The plan file, ``plan.json``: everything needed to execute a plan later, on a robot or in the physics.

Schema ``sponge.plan/1`` (lengths in metres, angles in degrees, quaternions [qx, qy, qz, qw], all in
the dish frame: the frame of the cloud the plan was made on, Z up):

- ``schema``, ``created`` (UTC ISO time), ``package_version``, ``command``.
- ``dish``: ``name`` and ``source``: how to rebuild the dish for execution: built-in family,
  parameters (and seed), or mesh ``path`` + ``sha256`` + ``up_axis``, or ``cloud_path`` for a plan
  made from a scan (no mesh: it cannot be executed in the physics); ``placement`` (a turn about the
  vertical ``yaw_deg`` and a ``translation``) when the dish was moved before it was seen.
- ``cloud``: ``points`` and ``normals`` (N x 3), ``camera_position``, ``point_area`` (m^2 per point).
- ``sponge``: the sponge spec; ``press``: the press spec (``force`` N, ...).
- ``model``: ``name`` and ``path`` ("default" is the bundled model) and its card's ``arch``/``dataset``.
- ``settings``: the planner settings (planner, target, centres, yaws, seed, confidence, strokes, ...);
  ``start``: the start position or null. A plan with ``strokes`` true is made to be executed sliding.
- ``summary``: ``waypoints``, ``predicted_coverage`` (fraction of cloud points the plan covers by
  its own rule: in a predicted map, or touched with probability ``confidence`` by the presses, and
  with ``strokes`` by the slides between them too), ``path_length_m`` (open path between press
  points), ``lower_bound`` (fewest presses possible for the target with these candidates, or null),
  ``candidates``, ``unreachable_points``, ``target_used`` (the coverage planned for after
  ``settings.out_of_reach``; null: every reachable point), ``cloud_points`` and ``point_spacing_m``
  (the side of the area per point: a dish gets more or fewer points than asked for where that many
  would lie outside the model's training spacing, see ``perception.density``), ``plan_time_s`` and
  per-stage ``timings``.
- ``robot`` (only in a plan made with ``--robot``): the arm the presses were kept for (``robot``, ``urdf``,
  ``tip_frame``, ``start_joints``), ``object_pose`` (4x4, the dish frame in its base frame),
  ``tool_offset_m``, ``clearance_m`` (null: no collision check), ``candidates_kept`` and
  ``candidates_dropped``; ``sponge replan`` plans for the same arm.
- ``waypoints``: in visiting order, each with ``cloud_index``, ``position`` (the press point),
  ``normal`` (unit, out of the surface: the tool approaches along -normal), ``yaw_deg`` (the sponge's
  long side turned about the normal from the dish x axis carried onto the tangent plane),
  ``tool_quaternion`` (tool axes: x along the sponge's long side, y its short side, z = normal),
  ``approach_position`` and ``retreat_position`` (the press point moved ``approach_offset_m`` and
  ``retreat_offset_m`` along the normal), ``press_force_n`` and ``predicted_points`` (cloud indices the
  model predicts this press touches).
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from sponge.exceptions import InputError
from sponge.perception.camera import PointCloud
from sponge.perception.density import spacing
from sponge.plan.planner import Plan, PlanSettings
from sponge.sim.frames import tool_rotation

SCHEMA = "sponge.plan/1"


def _r(values, digits: int = 6):
    return np.round(np.asarray(values, dtype=float), digits).tolist()


def plan_record(plan: Plan, cloud: PointCloud, *, dish: dict, model: dict, sponge: dict, press: dict,
                start=None, approach_offset: float = 0.05, retreat_offset: float = 0.05,
                command: list[str] | None = None) -> dict:
    """The JSON-ready record of a plan (see the module docstring for the schema)."""
    from sponge import __version__

    waypoints = []
    for order, (index, yaw, contact) in enumerate(zip(plan.indices, plan.yaws, plan.maps)):
        point, normal = cloud.points[index], cloud.normals[index]
        rotation = tool_rotation(normal, yaw)
        waypoints.append({
            "order": order,
            "cloud_index": int(index),
            "position": _r(point),
            "normal": _r(normal),
            "yaw_deg": round(float(np.degrees(yaw)), 4),
            "tool_quaternion": _r(Rotation.from_matrix(rotation).as_quat(), 8),
            "approach_position": _r(point + approach_offset * normal),
            "retreat_position": _r(point + retreat_offset * normal),
            "press_force_n": float(press["force"]),
            "predicted_points": np.flatnonzero(contact).tolist(),
        })
    summary = {
        "waypoints": len(plan),
        "predicted_coverage": round(plan.coverage, 6),
        "path_length_m": round(plan.path_length, 5),
        "lower_bound": plan.lower_bound,
        "candidates": plan.candidates,
        "unreachable_points": len(plan.unreachable),
        "target_used": plan.target_used,
        "cloud_points": len(cloud),
        "point_spacing_m": round(spacing(cloud), 6),
        "plan_time_s": plan.timings["total"],
        "timings": plan.timings,
        "planner": plan.settings.planner,
        "model": model["name"],
    }
    return {
        "schema": SCHEMA,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "package_version": __version__,
        "command": command or [],
        "dish": dish,
        "cloud": {"points": _r(cloud.points), "normals": _r(cloud.normals),
                  "camera_position": _r(cloud.camera_position), "point_area": float(cloud.point_area)},
        "sponge": sponge,
        "press": press,
        "model": model,
        "settings": plan.settings.to_dict(),
        "start": None if start is None else _r(start),
        "approach_offset_m": approach_offset,
        "retreat_offset_m": retreat_offset,
        "unreachable_indices": plan.unreachable.tolist(),
        "summary": summary,
        "waypoints": waypoints,
    }


def write_json(path: str | Path, record: dict) -> None:
    """Write JSON atomically: a reader never sees half a file and a failure leaves the old one."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w") as f:
        json.dump(record, f, indent=1)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_plan(path: str | Path) -> dict:
    """Load and check a plan file; errors say what is wrong with it."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"plan file {str(path)!r} does not exist; make one with 'sponge plan --out DIR'")
    try:
        record = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as exc:
        raise InputError(f"{str(path)!r} is not a JSON plan file: {exc}") from None
    if not isinstance(record, dict) or record.get("schema") != SCHEMA:
        raise InputError(f"{str(path)!r} is not a sponge plan (schema {SCHEMA!r} expected)")
    missing = [k for k in ("dish", "cloud", "sponge", "press", "waypoints") if k not in record]
    if missing:
        raise InputError(f"plan file {str(path)!r} lacks {', '.join(missing)}; it may be truncated, plan again")
    return record


def presses_from_record(record: dict) -> tuple[list[int], list[float]]:
    """Cloud indices and yaws (radians) of a plan record's waypoints, in visiting order."""
    return ([w["cloud_index"] for w in record["waypoints"]],
            [float(np.radians(w["yaw_deg"])) for w in record["waypoints"]])


def settings_from_record(record: dict) -> PlanSettings:
    """The ``PlanSettings`` a plan record was made with (settings added since take their defaults)."""
    fields = {f.name for f in dataclasses.fields(PlanSettings)}
    saved = {k: v for k, v in record.get("settings", {}).items() if k in fields}
    return PlanSettings(**{**saved, "yaws_deg": tuple(saved.get("yaws_deg", PlanSettings().yaws_deg))})


def cloud_from_record(record: dict) -> PointCloud:
    c = record["cloud"]
    return PointCloud(np.asarray(c["points"], float), np.asarray(c["normals"], float),
                      np.asarray(c["camera_position"], float), float(c["point_area"]))
