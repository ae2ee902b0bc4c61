"""The coverage planner: candidates -> predicted coverage matrix -> set cover -> tour -> waypoints."""

from __future__ import annotations

import dataclasses
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from sponge.exceptions import InputError
from sponge.model.base import ContactModel
from sponge.perception.camera import PointCloud
from sponge.plan.candidates import DEFAULT_YAWS_DEG, Candidates, candidates_at, fits, make_candidates, spread_out
from sponge.plan.cover import (OUT_OF_REACH, Cover, check_reachable, cover_program, covered_by, fewest,
                               greedy_cover, ilp_cover, lp_relaxation, needed_points, random_covers, reachable,
                               reaches, rounded_cover, searched_cover)
from sponge.plan.shorten import shorten_tour
from sponge.plan.strokes import StrokePredictor, prune_with_strokes
from sponge.plan.tour import order_twins, path_length, shortest_tour, two_opt
from sponge.sim.press import PressSpec
from sponge.sim.sponge_body import SpongeSpec

PLANNERS = ("paper", "greedy", "ilp")
MIN_CLOUD_POINTS = 64


@dataclasses.dataclass(frozen=True)
class PlanSettings:
    """How a plan is made.

    Attributes:
        planner: "paper" (random covers + 2-opt), "greedy" or "ilp" (set cover + routing).
        target: Fraction of the cloud's points the plan must cover; None: every point a candidate reaches.
        centres: Farthest-point-sampled candidate points (each with every yaw in ``yaws_deg``).
        yaws_deg: Candidate yaws (degrees); the sponge is symmetric under a half turn.
        n_sets: Random covers tried by the paper planner.
        time_limit: Seconds of branch and bound for the integer program, beside the LP's rounding (the
            best cover found is kept); 0: none (in 0.3 s it found no cover as small as the rounding's
            on the built-in and YCB dishes, and held up the plate's plan by 0.25 s).
        seed: Seeds the candidate sampling and the paper planner.
        fill_gaps: Add candidates centred on the points no candidate covers (one more round of
            predictions; off for the oracle, whose every prediction is a simulated press).
        confidence: For greedy/ilp: a point counts as covered when the chosen presses together
            touch it with at least this probability (1 - prod(1 - p), presses taken as independent),
            so points the model is unsure of get more than one press. None: a point is covered by a
            press whose probability reaches the model's own threshold (its F1-tuned decision). The
            paper planner always uses the threshold.
        strokes: For greedy/ilp: the plan is for execution with the sponge sliding between presses
            (``execute --slide``): what the slides are predicted to wipe counts toward coverage, and
            presses that then add nothing are dropped (``plan/strokes.py``).
        stroke_spacing: With ``strokes``: a slide's wipe is predicted as presses this many metres apart
            along its course. Coarser is faster and keeps more presses (on the goal benchmark's
            placements 2.25 / 3 cm against 1.5 cm: 0.64 / 0.34x the strokes' time, 15 / 25% more
            presses; ``benchmarks/stroke_spacing.py``).
        stroke_trust: With ``strokes``: the share of the model's probability a slide's wipe counts with
            (slides stop early now and then). At 0.9 or less, with ``confidence`` 0.9, no point is
            covered by a stroke alone.
        out_of_reach: For greedy/ilp, when no candidate set reaches ``target``: "stop" (an error naming the
            best reachable coverage), "max" (every reachable point) or "scale" (``target`` of the
            reachable points).
        shorten: For greedy/ilp: drop redundant presses and swap presses for nearer ones that keep
            the target covered, for a shorter tour (``plan/shorten.py``); off: the solver's cover as is.
        cover_search: For ilp: steps of a ruin-and-recreate search for a smaller cover after the LP's
            rounding (``plan.cover.searched_cover``; ~1.5-2 ms a step; it stops at the LP bound). 0: none.
    """

    planner: str = "ilp"
    target: float | None = 1.0
    centres: int = 128
    yaws_deg: tuple = DEFAULT_YAWS_DEG
    n_sets: int = 50
    time_limit: float = 0.0
    seed: int = 0
    confidence: float | None = None
    fill_gaps: bool = True
    strokes: bool = False
    stroke_spacing: float = 0.015
    stroke_trust: float = 0.75
    out_of_reach: str = "stop"
    shorten: bool = True
    cover_search: int = 0

    def __post_init__(self):
        if self.confidence is not None and not 0 < self.confidence < 1:
            raise InputError(f"--confidence must be a probability in (0, 1), got {self.confidence}")
        if self.planner not in PLANNERS:
            raise InputError(f"unknown planner {self.planner!r}; use one of {', '.join(PLANNERS)}")
        if self.strokes and self.planner == "paper":
            raise InputError("--strokes needs --planner greedy or ilp (the paper planner plans isolated presses)")
        if self.out_of_reach not in OUT_OF_REACH:
            raise InputError(f"unknown --out-of-reach {self.out_of_reach!r}; use one of {', '.join(OUT_OF_REACH)}")
        if self.centres < 1:
            raise InputError(f"--centres must be at least 1, got {self.centres}")
        if not 0.001 <= self.stroke_spacing <= 0.1:
            raise InputError(f"--stroke-spacing must be 0.001-0.1 m, got {self.stroke_spacing}")
        if self.cover_search < 0:
            raise InputError(f"--cover-search must be 0 or more steps, got {self.cover_search}")
        if not 0 < self.stroke_trust <= 1:
            raise InputError(f"--stroke-trust must be a fraction in (0, 1], got {self.stroke_trust}")

    def to_dict(self) -> dict:
        return {**dataclasses.asdict(self), "yaws_deg": list(self.yaws_deg)}


@dataclasses.dataclass(frozen=True, eq=False)
class Plan:
    """An ordered list of presses on a cloud and what the model predicts they cover.

    Attributes:
        indices, yaws: (W,) cloud indices and yaws (radians) of the presses, in visiting order.
        maps: (W, N) bool predicted contact maps of the presses (at the model's threshold), in order.
        covered: (N,) bool points the plan covers by the planner's own rule (see ``confidence``).
        counts: (N,) int how many presses are predicted to touch each point.
        lower_bound: No plan from these candidates covers the target with fewer presses (or None).
        candidates: How many candidate maps were predicted (by the paper planner: in all its covers).
        unreachable: Cloud indices no candidate is predicted to cover.
        path_length: Open path between the press points, from ``start`` when given (m).
        target_used: The coverage the cover was asked for after ``out_of_reach`` (None: every reachable
            point); the paper planner's is its target.
        timings: Seconds spent per stage ("candidates", "predict", "cover", "tour", "total"; "bound": the LP
            relaxation, and for ilp the cover rounded from it, solved beside the cover).
    """

    indices: np.ndarray
    yaws: np.ndarray
    maps: np.ndarray
    covered: np.ndarray
    counts: np.ndarray
    lower_bound: int | None
    candidates: int
    unreachable: np.ndarray
    path_length: float
    target_used: float | None
    timings: dict
    settings: PlanSettings

    @property
    def coverage(self) -> float:
        return float(self.covered.mean())

    def __len__(self) -> int:
        return len(self.indices)


def check_cloud(cloud: PointCloud) -> None:
    """Refuse clouds a plan cannot be made on."""
    points, normals = np.asarray(cloud.points), np.asarray(cloud.normals)
    if len(points) < MIN_CLOUD_POINTS:
        raise InputError(f"the cloud has {len(points)} points; a plan needs at least {MIN_CLOUD_POINTS} "
                         "(use a denser scan or a larger --points)")
    if not (np.all(np.isfinite(points)) and np.all(np.isfinite(normals))):
        raise InputError("the cloud has NaN or infinite coordinates or normals; remove those points first")
    spacing = np.sqrt(cloud.point_area)
    if not np.isfinite(spacing) or spacing > 0.02:
        raise InputError(f"the cloud is too sparse ({spacing * 100:.1f} cm between points; at most 2 cm) "
                         "for the sponge's contact to be resolved: use more points")


def plan_coverage(cloud: PointCloud, model: ContactModel, settings: PlanSettings = PlanSettings(),
                  start=None, sponge: SpongeSpec = SpongeSpec(), spec: PressSpec = PressSpec(),
                  clean=None, admissible=None) -> Plan:
    """Plan presses that cover ``settings.target`` of ``cloud`` with as few presses as possible.

    ``clean``: (N,) bool points already clean (seen so after an earlier pass): they count as covered
    and no press is planned for them, so the plan covers the target with presses on the rest.
    ``admissible``: (indices, yaws) -> (K,) bool, the presses allowed (a robot's reach and room,
    ``robot.export.PressFilter``); None: every press the sponge fits.
    """
    check_cloud(cloud)
    clean = _clean_mask(clean, len(cloud))
    began = time.perf_counter()
    timings = {}

    def probabilities(indices, yaws):
        return model.predict(cloud, np.asarray(indices), np.asarray(yaws, dtype=float))

    if settings.confidence is None:
        need = 1.0

        def strengths(probs):
            return (probs >= model.threshold).astype(float)
    else:
        need = -np.log1p(-settings.confidence)

        def strengths(probs):
            # -ln(1 - p) adds up over presses to -ln P(missed by all); p < 0.05 counts as no contact.
            return np.where(probs >= 0.05, -np.log1p(-np.minimum(probs, 0.999)), 0.0)

    if settings.planner == "paper":
        def predict(indices, yaws):
            return probabilities(indices, yaws) >= model.threshold

        def allowed(index, yaw):
            return fits(cloud, index, yaw, sponge, spec) and (admissible is None or bool(admissible([index], [yaw])[0]))

        presses, maps, scored = random_covers(predict, allowed, len(cloud),
                                              settings.target, settings.n_sets, settings.seed, clean=clean)
        timings["cover"] = time.perf_counter() - began
        indices = np.array([p[0] for p in presses], dtype=int)
        yaws = np.array([p[1] for p in presses], dtype=float)
        covered = maps.any(axis=0) | clean
        lower_bound, unreachable, target_used = None, np.zeros(0, dtype=int), settings.target
        tic = time.perf_counter()
        order = two_opt(cloud.points[indices], start)
        indices, yaws, maps = indices[order], yaws[order], maps[order]
        timings["tour"] = time.perf_counter() - tic
    else:
        candidates = _admitted(make_candidates(cloud, settings.centres, settings.yaws_deg, sponge, spec, settings.seed),
                               admissible)
        timings["candidates"] = time.perf_counter() - began
        tic = time.perf_counter()
        probs = probabilities(candidates.indices, candidates.yaws)
        if settings.fill_gaps:
            candidates, probs = _fill_gaps(cloud, probabilities, candidates, probs, strengths, need, settings,
                                           sponge, spec, clean, admissible)
        timings["predict"] = time.perf_counter() - tic
        matrix = strengths(probs)
        # Clean points need nothing more: their columns are covered whatever the presses.
        matrix[:, clean] = need
        matrix = matrix.astype(float, copy=False)  # what the cover works in: converted once, not per step
        unreachable = np.flatnonzero(~reachable(matrix, need))
        needed = check_reachable(matrix, settings.target, need, settings.out_of_reach)
        target_used = settings.target
        if settings.target is not None and needed < needed_points(settings.target, len(cloud)):  # out of reach
            target_used = None if settings.out_of_reach == "max" or needed == 0 else needed / len(cloud)
        if clean.sum() >= needed:  # clean enough already (or nothing dirty is in reach)
            timings["total"] = time.perf_counter() - began
            return Plan(indices=np.zeros(0, dtype=int), yaws=np.zeros(0), maps=np.zeros((0, len(cloud)), dtype=bool),
                        covered=clean.copy(), counts=np.zeros(len(cloud), dtype=int), lower_bound=0,
                        candidates=len(candidates), unreachable=unreachable, path_length=0.0,
                        target_used=target_used, timings={k: round(v, 4) for k, v in timings.items()},
                        settings=settings)
        # The LP relaxation takes as long as the cover on some dishes (0.6 s on the built-in bowl);
        # HiGHS releases the GIL, so it is solved beside greedy and the branch and bound, on the
        # other core. For the ILP planner its solution is also rounded into covers, and the smallest
        # cover wins (in 0.3 s the branch and bound rarely finishes its root node).
        tic_cover = time.perf_counter()
        program = cover_program(matrix, target_used, need)
        with ThreadPoolExecutor(max_workers=1) as pool:
            relaxed = pool.submit(_timed, _relax, matrix, target_used, need, program, settings.planner == "ilp")
            cover: Cover = (ilp_cover(matrix, target_used, settings.time_limit, need, lower_bound=False,
                                      program=program)
                            if settings.planner == "ilp" else greedy_cover(matrix, target_used, need))
            (relaxation, rounded), timings["bound"] = relaxed.result()
        rows = cover.rows if rounded is None else fewest([cover.rows, rounded.rows])
        if settings.planner == "ilp" and settings.cover_search:
            rows = searched_cover(matrix, rows, target_used, need, settings.cover_search, settings.seed,
                                  weight=relaxation.x + 1e-3, lower_bound=relaxation.bound)
        timings["cover"] = time.perf_counter() - tic_cover
        tic = time.perf_counter()  # the tour: rows come back in visiting order
        positions = cloud.points[candidates.indices]
        rows = (shorten_tour(matrix, rows, positions, needed, need, start) if settings.shorten
                else rows[shortest_tour(positions[rows], start)])
        rows = rows[order_twins(candidates.indices[rows], candidates.yaws[rows])]
        timings["tour"] = time.perf_counter() - tic
        indices, yaws = candidates.indices[rows], candidates.yaws[rows]
        maps, covered = probs[rows] >= model.threshold, covered_by(matrix, rows, need)
        lower_bound, scored = max(relaxation.bound, cover.lower_bound or 0), len(candidates)
    if settings.strokes:
        tic = time.perf_counter()
        strokes = StrokePredictor(cloud, probabilities, strengths, settings.stroke_spacing, settings.stroke_trust)
        needed = None if target_used is None else min(needed, int(covered.sum()))
        kept, total = prune_with_strokes(indices, yaws, matrix[rows], strokes, need, needed)
        indices, yaws, maps, covered = indices[kept], yaws[kept], maps[kept], reaches(total, need)
        scored += strokes.maps
        timings["strokes"] = time.perf_counter() - tic
    timings["total"] = time.perf_counter() - began
    return Plan(indices=indices, yaws=yaws, maps=maps, covered=covered, counts=maps.sum(axis=0).astype(int),
                lower_bound=lower_bound, candidates=int(scored), unreachable=unreachable,
                path_length=path_length(cloud.points, indices, start), target_used=target_used,
                timings={k: round(v, 4) for k, v in timings.items()}, settings=settings)


def _clean_mask(clean, n_points: int) -> np.ndarray:
    if clean is None:
        return np.zeros(n_points, dtype=bool)
    clean = np.asarray(clean)
    if clean.shape != (n_points,) or clean.dtype != bool:
        raise InputError(f"the clean points must be a bool mask over the cloud's {n_points} points, "
                         f"got {clean.dtype} of shape {clean.shape}")
    return clean


def _relax(matrix, target, need, program, rounding: bool):
    """The LP relaxation and, with ``rounding``, the cover rounded from it (None without)."""
    relaxation = lp_relaxation(matrix, target, need, program)
    return relaxation, rounded_cover(matrix, relaxation, target, need) if rounding else None


def _timed(function, *args):
    tic = time.perf_counter()
    return function(*args), time.perf_counter() - tic


def _admitted(candidates: Candidates, admissible) -> Candidates:
    if admissible is None or len(candidates) == 0:
        return candidates
    keep = np.asarray(admissible(candidates.indices, candidates.yaws), dtype=bool)
    return Candidates(candidates.indices[keep], candidates.yaws[keep])


def _fill_gaps(cloud, probabilities, candidates: Candidates, probs, strengths, need, settings, sponge, spec, clean,
               admissible=None):
    """Add candidates centred on the dirty points the candidates cannot cover (once), so few stay unreachable."""
    gaps = np.flatnonzero(~reachable(strengths(probs), need) & ~clean)
    if len(gaps) == 0:
        return candidates, probs
    # One new centre per cluster of gaps: the first gap point left, then those over 1 cm from it, ...
    extra = _admitted(candidates_at(cloud, spread_out(cloud.points, gaps, 0.01), settings.yaws_deg, sponge, spec),
                      admissible)
    if len(extra) == 0:
        return candidates, probs
    return candidates.extended(extra.indices, extra.yaws), np.vstack(
        [probs, probabilities(extra.indices, extra.yaws)])
