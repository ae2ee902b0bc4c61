"""Sliding the pressed sponge over the surface from one waypoint to the next (en-route contact).

The sponge stays pressed with the same force while the tool follows the shortest path over the
cloud's surface between the two press points, its normal following the (smoothed) surface normal
and its yaw turning evenly (the short way round, modulo the sponge's half-turn symmetry). As in a
press, the tool stands still and the dish is moved: every step places the dish so that the path's
next point lies under the finger. Contact is labelled along the way with the press's own rule.
"""

from __future__ import annotations

import dataclasses
import time

import mujoco
import numpy as np
from scipy.sparse import csgraph, csr_matrix
from scipy.spatial import cKDTree

from sponge.perception.camera import PointCloud
from sponge.sim.frames import half_turn_yaw
from sponge.sim.labels import LabelRule
from sponge.sim.press import (PressResult, PressSpec, current_contact, finish, press, press_frame, settle,
                              unstable)
from sponge.sim.scene import PressScene


@dataclasses.dataclass(frozen=True, eq=False)
class SlideResult:
    """A slide to the next waypoint and the press it ends in.

    Attributes:
        swept: (N,) bool cloud points touched on the way (the arrival's contact not included).
        arrival: The press at the next waypoint, settled at the end of the slide.
        failure: Why the slide stopped early or was not made ("" when it reached the waypoint).
        length: Length of the way taken (m): over the surface, or straight when lifted over an edge.
    """

    swept: np.ndarray
    arrival: PressResult
    failure: str
    length: float


class SurfaceGraph:
    """Shortest paths over a cloud's surface, through its k-nearest-neighbour graph (built once)."""

    def __init__(self, cloud: PointCloud, neighbours: int = 8):
        self.cloud = cloud
        self.tree = cKDTree(cloud.points)
        distance, nearest = self.tree.query(cloud.points, k=neighbours + 1)
        rows = np.repeat(np.arange(len(cloud)), neighbours)
        graph = csr_matrix((distance[:, 1:].ravel(), (rows, nearest[:, 1:].ravel())), shape=(len(cloud),) * 2)
        # Either direction of a neighbour pair, made once: Dijkstra on it directed is 1.5x as fast as
        # undirected on the one-way graph, same paths.
        self.graph = graph.maximum(graph.T).tocsr()
        self._predecessors: dict[int, np.ndarray] = {}  # per start point: a plan's strokes share their ends

    def path(self, start: int, end: int, spacing: float, normal_radius: float = 0.01):
        """Points and unit normals every ``spacing`` metres along the shortest path from start to end.

        Normals are the cloud's normals averaged within ``normal_radius`` of each path point, so the
        tool does not wobble with noise; at both ends they are the press frames' own.
        """
        cloud = self.cloud
        start, end = int(start), int(end)
        predecessors = self._predecessors.get(start)
        if predecessors is None:
            _, predecessors = csgraph.dijkstra(self.graph, indices=start, return_predecessors=True)
            self._predecessors[start] = predecessors
        nodes = [end]
        while nodes[-1] != start and predecessors[nodes[-1]] >= 0:
            nodes.append(int(predecessors[nodes[-1]]))
        if nodes[-1] != start:  # disconnected pieces of cloud: go straight
            nodes = [end, start]
        polyline = cloud.points[nodes[::-1]]
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(polyline, axis=0), axis=1))])
        samples = np.linspace(0.0, arc[-1], max(2, int(np.ceil(arc[-1] / spacing)) + 1))
        points = np.stack([np.interp(samples, arc, polyline[:, i]) for i in range(3)], axis=1)
        normals = np.zeros_like(points)
        for k, around in enumerate(self.tree.query_ball_point(points, normal_radius)):
            normals[k] = cloud.normals[around].sum(axis=0) if around else cloud.normals[self.tree.query(points[k])[1]]
        normals[0], normals[-1] = cloud.normals[start], cloud.normals[end]
        return points, normals / np.linalg.norm(normals, axis=1, keepdims=True)


@dataclasses.dataclass(frozen=True, eq=False)
class Course:
    """Where the tool goes on a slide: (S, 3) points, (S, 3) normals and (S,) yaws, or why it lifts."""

    points: np.ndarray
    normals: np.ndarray
    yaws: np.ndarray
    lifted: str

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())


def slide_course(graph: SurfaceGraph, start: int, start_yaw: float, end: int, end_yaw: float, spacing: float,
                 max_bend_deg: float = 45.0) -> Course:
    """The course of a slide, sampled every ``spacing`` metres (shared by execution and planning).

    A path that bends the tool by more than ``max_bend_deg`` within a centimetre (over a rim or an
    edge) is not slid (``lifted`` says why): the tool lifts off and presses afresh, as a robot would.
    The yaw turns evenly, the short way round modulo the sponge's half-turn symmetry.
    """
    points, normals = graph.path(start, end, spacing)
    span = max(1, int(round(0.01 / spacing)))
    bend = np.degrees(np.arccos(np.clip(np.sum(normals[span:] * normals[:-span], axis=1), -1, 1)))
    too_sharp = len(bend) and bend.max() > max_bend_deg
    lifted = f"lifted: the path bends {bend.max():.0f} deg within 1 cm" if too_sharp else ""
    turn = half_turn_yaw(end_yaw - start_yaw)
    return Course(points, normals, start_yaw + turn * np.linspace(0.0, 1.0, len(points)), lifted)


def turning_gently(course: Course, max_turn_deg: float) -> Course:
    """``course`` with its steps split so that the tool turns by at most ``max_turn_deg`` a step.

    The normals jump where the course's smoothed normals meet the press frames' own at its ends
    (up to 25 deg on a bowl's wall in one step), and a slide between two yaws at one point turns by
    up to 90 deg in one: the pressed sponge cannot follow such a step (its nodes fly off), so the
    tool turns there over as many steps as it needs, nearly in place.
    """
    normals, yaws = course.normals, course.yaws
    tilt = np.degrees(np.arccos(np.clip(np.sum(normals[1:] * normals[:-1], axis=1), -1, 1)))
    spin = np.degrees(np.abs(np.diff(yaws)))
    pieces = np.maximum(1, np.ceil(np.maximum(tilt, spin) / max_turn_deg)).astype(int)
    at = np.concatenate([[0.0]] + [k + np.arange(1, p + 1) / p for k, p in enumerate(pieces)])
    steps = np.arange(len(yaws))
    points = np.stack([np.interp(at, steps, course.points[:, i]) for i in range(3)], axis=1)
    normals = np.stack([np.interp(at, steps, normals[:, i]) for i in range(3)], axis=1)
    return Course(points, normals / np.linalg.norm(normals, axis=1, keepdims=True), np.interp(at, steps, yaws),
                  course.lifted)


def _stepped_course(scene: PressScene, graph: SurfaceGraph, start: int, start_yaw: float, end: int, end_yaw: float,
                    speed: float, max_bend_deg: float) -> Course:
    """The course of ``slide``: one point per physics step at ``speed``."""
    return slide_course(graph, start, start_yaw, end, end_yaw, speed * scene.model.opt.timestep, max_bend_deg)


def slide_lifts(scene: PressScene, graph: SurfaceGraph, start: int, start_yaw: float, end: int, end_yaw: float,
                speed: float = 0.05, max_bend_deg: float = 45.0) -> str:
    """Why ``slide`` with these arguments would lift off and press afresh ("" when it slides)."""
    return _stepped_course(scene, graph, start, start_yaw, end, end_yaw, speed, max_bend_deg).lifted


def slide(scene: PressScene, cloud: PointCloud, start: int, start_yaw: float, end: int, end_yaw: float,
          spec: PressSpec = PressSpec(), rule: LabelRule = LabelRule(), speed: float = 0.05,
          label_spacing: float = 0.002, max_bend_deg: float = 45.0, max_turn_deg: float | None = 0.5,
          graph: SurfaceGraph | None = None) -> SlideResult:
    """Slide from the press at (start, start_yaw), which ``scene`` holds settled, to (end, end_yaw).

    The tool follows ``slide_course``; a course that lifts is flown over and pressed afresh.

    Args:
        speed: Tool speed over the surface (m/s).
        label_spacing: Contact is labelled every this many metres of path.
        max_turn_deg: The tool turns by at most this much a step (``turning_gently``; None: no limit).
        graph: The cloud's ``SurfaceGraph``, when the caller slides over the same cloud many times.
    """
    began = time.perf_counter()
    m, d = scene.model, scene.data
    dt = m.opt.timestep
    course = _stepped_course(scene, graph or SurfaceGraph(cloud), start, start_yaw, end, end_yaw, speed, max_bend_deg)
    if course.lifted:  # through the air instead: the straight way
        arrival = press(scene, cloud, end, end_yaw, spec, rule)
        return SlideResult(np.zeros(len(cloud), dtype=bool), arrival, course.lifted,
                           float(np.linalg.norm(cloud.points[end] - cloud.points[start])))
    if max_turn_deg is not None:
        course = turning_gently(course, max_turn_deg)
    points, normals, yaws, length = course.points, course.normals, course.yaws, course.length
    label_every = max(1, int(round(label_spacing / (speed * dt))))
    swept = np.zeros(len(cloud), dtype=bool)
    failure = ""
    for k in range(1, len(points)):
        _, dish_rotation, dish_translation = press_frame(points[k], normals[k], yaws[k])
        scene.place_dish(dish_rotation, dish_translation)
        mujoco.mj_step(m, d)
        failure = unstable(scene, spec)
        if failure:
            break
        if k % label_every == 0:
            contact, _, _, penetration = current_contact(scene, cloud, dish_rotation, dish_translation, rule)
            if penetration <= spec.max_penetration:
                swept |= contact
    if failure:  # start the next press afresh, as a robot would after lifting off
        arrival = press(scene, cloud, end, end_yaw, spec, rule)
        return SlideResult(swept, arrival, f"slide stopped: {failure}", length)
    outcome, net, steps = settle(scene, spec, touched=True)
    arrival = finish(scene, cloud, end, float(yaws[-1]), spec, rule, outcome, net, steps, time.perf_counter() - began)
    if not arrival.converged:  # the sheared sponge did not settle: lift and press again, as a robot would
        retry = press(scene, cloud, end, end_yaw, spec, rule)
        return SlideResult(swept, retry, f"pressed again: the slide's arrival failed ({arrival.failure})", length)
    return SlideResult(swept, arrival, "", length)
