"""Strokes: count what the sponge wipes while it slides between presses, and drop the presses that then add nothing.

A plan executed with ``sponge execute --slide`` keeps the sponge pressed from one waypoint to the
next, along the course ``sim.slide.slide_course`` lays out (the shortest way over the surface, the
yaw turning evenly, lifted over sharp bends). What it touches on the way is predicted with the same
contact model, as presses every ``spacing`` metres along that course, and a point swept by a stroke
counts toward coverage with the strength of its most confident press along it, its probability
scaled by ``trust``: a slide can stop early (the sheared sponge goes unstable and the robot lifts
off: 16 of 43 slides of a 44-press plan on the built-in plate, most of them after part of the way),
while where a slide holds, the predicted stroke contact is 0.8-1.0 precise and finds 0.6-0.85 of
what the sponge really wipes (NOTES.md).

Pruning then goes through the presses, those that cover fewest points alone first, and removes a
press when the plan still covers the target without it and with the stroke that now joins its
neighbours; the visiting order of the rest is kept.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from sponge.perception.camera import PointCloud
from sponge.plan.cover import reaches
from sponge.sim.frames import tool_rotations
from sponge.sim.slide import SurfaceGraph, slide_course, turning_gently


class StrokePredictor:
    """Predicted strength per cloud point of the stroke from one press to the next (cached).

    A stroke is predicted as the presses at its ends and presses every ``spacing`` metres between
    them, each moved rigidly with the tool along the course, every ``sweep_step`` metres (and
    ``sweep_turn_deg`` degrees of turn) to halfway to the next: what a dragged sponge wipes between
    two static footprints, and what a sponge turned in place wipes (a stroke between two yaws at
    one point). A moved map's value lands on the cloud point nearest to where it went (within
    ``tolerance``); a point's probability is the best any of them gives it.

    Args:
        probabilities: (indices, yaws) -> (K, N) the contact model's probabilities.
        strengths: (K, N) probabilities -> strengths, the cover's unit.
        ends: (index, yaw) -> (N,) probabilities of the presses the strokes join, where they are known
            already (the others are predicted when needed).
    """

    def __init__(self, cloud: PointCloud, probabilities, strengths, spacing: float = 0.045, trust: float = 0.75,
                 ends: dict | None = None, sweep_step: float = 0.01, sweep_turn_deg: float = 10.0,
                 reach: float = 0.09):
        self.cloud, self.probabilities, self.strengths, self.spacing = cloud, probabilities, strengths, spacing
        self.trust, self.sweep_step, self.sweep_turn_deg = trust, sweep_step, sweep_turn_deg
        self.graph = SurfaceGraph(cloud)
        distance, _ = self.graph.tree.query(cloud.points, k=2)
        self.z_tolerance = 0.01
        self._ends = {self._end_key(i, y): np.asarray(p) for (i, y), p in (ends or {}).items()}
        self._cell = float(np.median(distance[:, 1]))
        self._footprints: dict = {}  # (index, frame yaw) -> row of the grids, or None
        self._grids = self._heights = np.zeros((0, 0, 0))
        # Footprint grids reach this many cells either side of the tool: the sponge's half diagonal and more.
        self._reach = reach
        self._half = int(np.ceil(reach / self._cell))
        self._cache: dict = {}
        self.maps = 0  # contact maps predicted so far

    def __call__(self, start: int, start_yaw: float, end: int, end_yaw: float) -> np.ndarray:
        self.prefetch([(start, start_yaw, end, end_yaw)])
        return self._cache[self._key(start, start_yaw, end, end_yaw)]

    def known(self, start, start_yaw, end, end_yaw) -> bool:
        return self._key(start, start_yaw, end, end_yaw) in self._cache

    @staticmethod
    def _key(start, start_yaw, end, end_yaw):
        return int(start), float(start_yaw), int(end), float(end_yaw)

    @staticmethod
    def _end_key(index, yaw):
        return int(index), float(yaw)

    def _build_footprints(self, needed: dict) -> None:
        """Grids of the maps of the presses in ``needed`` ((index, frame yaw) -> (N,) probabilities).

        A map's points (p >= 0.05) fill a grid over its tool frame's x and y, cells as wide as the
        cloud's spacing; an empty cell takes the best of its eight neighbours (the cloud's points do
        not fall one to a cell), and each cell keeps the surface's height there, so that a point on a
        wall beyond it is not taken for the surface under the tool. ``self._footprints`` gets each
        press's row in the grids (None where its map touches nothing).
        """
        todo = [key for key in needed if key not in self._footprints]
        if not todo:
            return
        probs = np.stack([needed[key] for key in todo])
        owner, hot = np.nonzero(probs >= 0.05)
        indices = np.array([key[0] for key in todo])
        rotations = tool_rotations(self.cloud.normals[indices], [key[1] for key in todo])
        local = np.einsum("pj,pji->pi", self.cloud.points[hot] - self.cloud.points[indices[owner]], rotations[owner])
        cells = np.floor(local[:, :2] / self._cell).astype(int) + self._half + 1
        size = 2 * self._half + 3  # a border of empty cells all round
        keep = np.all((cells >= 1) & (cells < size - 1), axis=1)
        owner, hot, local, cells = owner[keep], hot[keep], local[keep], cells[keep]
        grid, height, count = (np.zeros((len(todo), size, size)) for _ in range(3))
        at = (owner, cells[:, 0], cells[:, 1])
        np.maximum.at(grid, at, probs[owner, hot])
        np.add.at(height, at, local[:, 2])
        np.add.at(count, at, 1)
        inner = slice(1, size - 1)
        shifted = [(slice(1 + i, size - 1 + i), slice(1 + j, size - 1 + j))
                   for i in (-1, 0, 1) for j in (-1, 0, 1) if i or j]
        near_grid = np.max([grid[:, a, b] for a, b in shifted], axis=0)
        near_height = np.sum([height[:, a, b] for a, b in shifted], axis=0)
        near_count = np.sum([count[:, a, b] for a, b in shifted], axis=0)
        empty = count[:, inner, inner] == 0
        grid[:, inner, inner] = np.where(empty, near_grid, grid[:, inner, inner])
        height[:, inner, inner] = np.where(empty, near_height, height[:, inner, inner])
        count[:, inner, inner] = np.where(empty, near_count, count[:, inner, inner])
        height = np.where(count > 0, height / np.maximum(count, 1), np.inf)
        touched = np.bincount(owner, minlength=len(todo)) > 0
        first = len(self._grids)
        self._grids = np.concatenate([self._grids, grid[touched]]) if first else grid[touched]
        self._heights = np.concatenate([self._heights, height[touched]]) if first else height[touched]
        rows = first + np.cumsum(touched) - 1
        for key, row, hit in zip(todo, rows, touched):
            self._footprints[key] = int(row) if hit else None

    def prefetch(self, strokes) -> None:
        """Predict the strokes (start, start_yaw, end, end_yaw) not cached yet, in one batch."""
        todo = [k for k in dict.fromkeys(self._key(*s) for s in strokes) if k not in self._cache]
        courses, presses = [], {}  # presses: (index, yaw) -> row of the batch of new maps
        for key in todo:
            self._cache[key] = np.zeros(len(self.cloud))
            course = turning_gently(slide_course(self.graph, *key, self.sweep_step), self.sweep_turn_deg)
            if course.lifted or len(course.points) < 3:  # lifted over an edge, or no way between the ends
                continue
            last = len(course.points) - 1
            between = max(0, int(np.ceil(course.length / self.spacing)) - 1)
            at = np.round(np.arange(1, between + 1) * last / (between + 1)).astype(int)
            _, nearest = self.graph.tree.query(course.points[at])
            chain = np.concatenate([[0], at, [last]])  # the course samples pressed: the ends and those between
            # Each press: its map's key and its tool frame's (at an end the course's yaw may be a half turn
            # from the press's: the same press, another frame).
            pressed = ([((key[0], key[1]), key[0], course.yaws[0])]
                       + [((int(i), float(course.yaws[a])), int(i), course.yaws[a]) for i, a in zip(nearest, at)]
                       + [((key[2], key[3]), key[2], course.yaws[-1])])
            for n, (press, *_) in enumerate(pressed):
                if not (n in (0, len(pressed) - 1) and press in self._ends):
                    presses.setdefault(press, len(presses))
            courses.append((key, course, chain, pressed))
        if presses:
            indices, yaws = map(np.asarray, zip(*presses))
            new = self.probabilities(indices, yaws)
            self.maps += len(presses)
        best = np.zeros((len(courses), len(self.cloud)))
        points, rotations, rows, grids = [], [], [], []  # per moved course sample
        for row, (key, course, chain, pressed) in enumerate(courses):
            maps = [self._ends[press] if n in (0, len(pressed) - 1) and press in self._ends else new[presses[press]]
                    for n, (press, *_) in enumerate(pressed)]
            for n in (0, len(pressed) - 1):  # ends predicted here serve the later strokes that share them
                self._ends.setdefault(pressed[n][0], maps[n])
            if len(maps) > 2:
                best[row] = np.max(maps[1:-1], axis=0)
            # Each course sample between the ends is wiped by the map of the press nearest along the course.
            samples = np.arange(1, len(course.points) - 1)
            owner = np.abs(samples[:, None] - chain[None, :]).argmin(axis=1)
            self._build_footprints({(int(index), float(yaw)): maps[c] for c, (_, index, yaw) in enumerate(pressed)})
            footprint = np.array([-1 if f is None else f for f in
                                  (self._footprints[(int(index), float(yaw))] for _, index, yaw in pressed)])
            moved = (samples != chain[owner]) & (footprint[owner] >= 0)  # a press's own sample: as predicted
            points.append(course.points[samples[moved]])
            rotations.append(tool_rotations(course.normals[samples[moved]], course.yaws[samples[moved]]))
            rows.append(np.full(moved.sum(), row))
            grids.append(footprint[owner[moved]])
        points = np.concatenate(points) if points else np.zeros((0, 3))
        if len(points):
            rotations, rows, grids = np.concatenate(rotations), np.concatenate(rows), np.concatenate(grids)
            # Cloud points within reach of each moved sample, in that sample's tool frame.
            pairs = self.graph.tree.sparse_distance_matrix(cKDTree(points), self._reach,
                                                           output_type="coo_matrix")
            cloud_index, sample = pairs.row, pairs.col
            local = np.einsum("pj,pji->pi", self.cloud.points[cloud_index] - points[sample], rotations[sample])
            cells = np.floor(local[:, :2] / self._cell).astype(int) + self._half + 1
            inside = np.all((cells >= 0) & (cells < 2 * self._half + 3), axis=1)
            cells, local, cloud_index, sample = cells[inside], local[inside], cloud_index[inside], sample[inside]
            grid = grids[sample]
            value = self._grids[grid, cells[:, 0], cells[:, 1]]
            surface = np.abs(local[:, 2] - self._heights[grid, cells[:, 0], cells[:, 1]]) < self.z_tolerance
            touched = surface & (value > 0)
            np.maximum.at(best, (rows[sample[touched]], cloud_index[touched]), value[touched])
        for row, (key, course, chain, pressed) in enumerate(courses):
            # What the ends press already is not wiped anew: a point counts where the stroke wipes it
            # harder than either end's own press.
            ends = np.maximum(self._ends[pressed[0][0]], self._ends[pressed[-1][0]])
            self._cache[key] = self.strengths(self.trust * np.where(best[row] > ends, best[row], 0.0))


def prune_with_strokes(indices, yaws, press_strengths: np.ndarray, strokes: StrokePredictor, need: float,
                       needed: int | None, passes: int = 2):
    """Drop presses the strokes make redundant; returns (kept positions, (N,) total strengths).

    Args:
        indices, yaws: The presses in visiting order.
        press_strengths: (W, N) strength of each press per point.
        needed: Points the plan must cover (None: every point it covers with all presses and strokes).
    """
    keep = list(range(len(indices)))

    def ends(a, b):
        return indices[a], yaws[a], indices[b], yaws[b]

    def stroke(a, b):
        return strokes(*ends(a, b))

    # The legs and the strokes that may replace a press, in one batch (more maps a batch, faster each).
    strokes.prefetch([ends(a, b) for a, b in zip(keep[:-1], keep[1:])]
                     + [ends(a, b) for a, b in zip(keep[:-2], keep[2:])])
    legs = [stroke(a, b) for a, b in zip(keep[:-1], keep[1:])]
    total = press_strengths.sum(axis=0) + (np.sum(legs, axis=0) if legs else 0.0)
    required = reaches(total, need) if needed is None else None

    def enough(strength) -> bool:
        covered = reaches(strength, need)
        return bool(covered[required].all()) if needed is None else int(covered.sum()) >= needed

    for _ in range(passes):
        removed = False
        covered = reaches(total, need)
        alone = (~reaches(total - press_strengths, need) & covered).sum(axis=1)  # points only this press holds
        order = sorted(keep, key=lambda p: alone[p])
        for n, press in enumerate(order):
            if len(keep) == 1:
                break
            at = keep.index(press)
            if 0 < at < len(keep) - 1 and not strokes.known(*ends(keep[at - 1], keep[at + 1])):
                # One at a time a stroke's few maps cost 3x as much each as in a batch: predict the joined
                # strokes of all the presses still to try, as they stand now (a removal changes two; after
                # the first pass this is where a pass's new joined strokes come from).
                strokes.prefetch([ends(keep[j - 1], keep[j + 1])
                                  for j in map(keep.index, order[n:]) if 0 < j < len(keep) - 1])
            trial = total - press_strengths[press]
            if at > 0:
                trial = trial - legs[at - 1]
            if at < len(keep) - 1:
                trial = trial - legs[at]
            joined = stroke(keep[at - 1], keep[at + 1]) if 0 < at < len(keep) - 1 else None
            if joined is not None:
                trial = trial + joined
            if not enough(trial):
                continue
            total, removed = trial, True
            del keep[at]
            if joined is not None:
                legs[at - 1:at + 1] = [joined]
            else:
                del legs[at - 1 if at > 0 else 0]
        if not removed:
            break
    return np.array(keep, dtype=int), total
