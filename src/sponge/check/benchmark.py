"""The paper's evaluation protocol: random placements of each dish, plan, execute, average coverage.

For every dish and placement (a turn about the vertical and a shift on the table) the dish is
captured, planned with every (model, planner) pair, and each plan is executed in the physics. Rows
are saved after every execution, so an interrupted benchmark resumes where it stopped.
"""

from __future__ import annotations

import dataclasses
import json
import statistics
import time
from pathlib import Path

import numpy as np

from sponge.check.passes import MAX_PASSES, replanner, wipe_in_passes
from sponge.check.repair import repairer
from sponge.exceptions import InputError
from sponge.geometry.dishes import Dish, place_dish
from sponge.geometry.mesh_io import resolve_dish
from sponge.perception.camera import PointCloud, look, sees_enough
from sponge.perception.density import at_density
from sponge.plan.candidates import DEFAULT_YAWS_DEG
from sponge.plan.plan_file import write_json
from sponge.plan.planner import PLANNERS, PlanSettings, plan_coverage
from sponge.plan.tour import path_length
from sponge.sim.sponge_body import SpongeSpec

MODELS = ("local", "paper", "rigid", "oracle")


@dataclasses.dataclass(frozen=True)
class BenchmarkSpec:
    """What to run.

    Attributes:
        dishes: Built-in names and/or mesh paths.
        placements: Random placements per dish.
        planners, models: Every pair is planned and executed ("paper" planner with the "oracle" model is
            skipped: its thousands of serial presses are what the oracle cannot afford).
        target: Planning coverage target (None: every point a candidate reaches).
        out_of_reach: Where no candidate set reaches ``target``: "max" plans every reachable point,
            "scale" ``target`` of the reachable points (``PlanSettings.out_of_reach``; recorded as
            ``target_used``).
        confidence: Probability at which a predicted point counts as covered (None: the model's threshold).
        centres: Candidate points for the learned and rigid models; ``oracle_centres`` for the oracle,
            whose every candidate is a simulated press.
        yaws_deg: Candidate yaws at each candidate point (``PlanSettings.yaws_deg``).
        points: Cloud size.
        paper_model, local_model: Folders of the trained paper and local models ("default": bundled).
        slide: Execute with the sponge sliding between waypoints (``execute(slide=True)``).
        reseat: Slide, and lift and press afresh at every waypoint slid into (``execute(reseat=True)``).
        strokes: Plan greedy/ilp for sliding (``PlanSettings.strokes``); implies ``slide``.
        stroke_trust: ``PlanSettings.stroke_trust`` of those plans.
        cover_search: ``PlanSettings.cover_search`` of the ILP plans.
        retries: Failed presses pressed again turned, then moved (``execute(retries=...)``).
        passes: Wipe in up to this many passes, each planned for what the earlier ones really missed
            (``check/passes.py``); 1: the plan executed open loop, as in the paper.
        repair: After every press, press at once where the plan's presses so far really missed and
            no later press is meant to reach (``check/repair.py``).
    """

    dishes: tuple[str, ...] = ("bowl", "plate", "pan", "square")
    up_axis: str = "z"
    placements: int = 20
    planners: tuple[str, ...] = PLANNERS
    models: tuple[str, ...] = ("local", "rigid")
    target: float | None = 0.98
    confidence: float | None = None
    out_of_reach: str = "max"
    centres: int = 128
    oracle_centres: int = 24
    yaws_deg: tuple[float, ...] = DEFAULT_YAWS_DEG
    points: int = 2048
    n_sets: int = 50
    seed: int = 0
    paper_model: str | None = None
    local_model: str = "default"
    slide: bool = False
    strokes: bool = False
    stroke_trust: float = 0.75
    cover_search: int = 0
    retries: int = 0
    passes: int = 1
    repair: bool = False
    reseat: bool = False

    def __post_init__(self):
        for option, given, choices in (("--dishes", self.dishes, "built-in names and/or mesh files"),
                                       ("--planners", self.planners, ", ".join(PLANNERS)),
                                       ("--models", self.models, ", ".join(MODELS))):
            if not given:
                raise InputError(f"{option} names nothing to run; give one or more of {choices}, comma-separated")
        for p in self.planners:
            if p not in PLANNERS:
                raise InputError(f"unknown planner {p!r} in --planners; use {', '.join(PLANNERS)}")
        for m in self.models:
            if m not in MODELS:
                raise InputError(f"unknown model {m!r} in --models; use {', '.join(MODELS)}")
        if "paper" in self.models and not self.paper_model:
            raise InputError("the paper model needs trained weights: give --paper-model DIR (sponge train --arch paper)")
        if self.out_of_reach not in ("max", "scale"):
            raise InputError(f"unknown --out-of-reach {self.out_of_reach!r} for a benchmark; use max or scale")
        if not 1 <= self.passes <= MAX_PASSES:
            raise InputError(f"--passes must be 1..{MAX_PASSES}, got {self.passes}")
        if self.placements < 1:
            raise InputError(f"--placements must be at least 1, got {self.placements}")
        # The plans' settings, refused here rather than in a worker after the first executions.
        PlanSettings(centres=self.centres, confidence=self.confidence, stroke_trust=self.stroke_trust,
                     cover_search=self.cover_search)

    def key(self) -> dict:
        skipped = ("dishes", "placements", "planners", "models")
        return {k: list(v) if isinstance(v, tuple) else v  # as JSON gives them back
                for k, v in dataclasses.asdict(self).items() if k not in skipped}


def placement(seed: int, dish: str, k: int) -> tuple[float, list[float]]:
    """The k-th random placement of a dish: yaw in [-180, 180) degrees, shift up to 10 cm on the table."""
    rng = np.random.default_rng([seed, k, *dish.encode()])
    return float(rng.uniform(-180, 180)), [float(rng.uniform(-0.1, 0.1)), float(rng.uniform(-0.1, 0.1)), 0.0]


def placed_cloud(base: Dish, dish_name: str, seed: int, k: int, points: int, spacing) -> tuple[Dish, PointCloud]:
    """The k-th placement of ``base`` (drawn from ``dish_name`` as written) and the cloud the benchmark plans on.

    ``spacing``: the learned models' training-cloud spacing range (``benchmark_spacing``; None: any).
    """
    dish = place_dish(base, *placement(seed, dish_name, k))
    return dish, at_density(sees_enough(look(dish), points).cloud, points, spacing)


def _learned_models(spec: BenchmarkSpec) -> dict:
    """The learned models the benchmark compares, loaded once (bad folders fail before anything runs)."""
    from sponge.model.nets import load_model

    folders = {"local": spec.local_model, "paper": spec.paper_model}
    return {name: load_model(folders[name]) for name in spec.models if name in folders}


def benchmark_sponge(learned: dict) -> SpongeSpec:
    """The sponge the learned models were trained for (the default one without them); they must agree."""
    sponges = {name: model.sponge for name, model in learned.items()}
    if len(set(sponges.values())) > 1:
        detail = ", ".join(f"{name} {list(s.size)} m" for name, s in sponges.items())
        raise InputError(f"the models were trained for different sponges ({detail}); compare models of one sponge")
    return next(iter(sponges.values()), SpongeSpec())


def benchmark_spacing(learned: dict) -> tuple[float, float] | None:
    """The point spacing range (m) the learned models' training clouds share (``perception.density``; None: any).

    Where their ranges do not overlap, the first model's wins.
    """
    ranges = [model.spacing_range for model in learned.values() if model.spacing_range is not None]
    if not ranges:
        return None
    low, high = max(r[0] for r in ranges), min(r[1] for r in ranges)
    return (low, high) if low <= high else ranges[0]


def _model(name: str, dish: Dish, learned: dict, sponge: SpongeSpec):
    from sponge.model.rigid import RigidFootprint
    from sponge.model.simulated import SimulatedContact

    if name in learned:
        return learned[name]
    if name == "rigid":
        return RigidFootprint(sponge)
    return SimulatedContact(dish, sponge)


def run_benchmark(spec: BenchmarkSpec, out: str | Path, log=print, workers: int = 1) -> list[dict]:
    """Run (or resume) the benchmark into ``out/results.json``; returns all rows.

    With ``workers`` > 1 the placements run side by side in that many processes (one thread each),
    each row saved as soon as its placement is done; the rows are returned in the serial order.
    """
    if workers < 1:
        raise InputError(f"--workers must be at least 1, got {workers}")
    dishes = [resolve_dish(d, spec.up_axis) for d in spec.dishes]
    learned = _learned_models(spec)
    benchmark_sponge(learned)  # models of different sponges are refused before anything runs
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {str(out)!r} is a file; give a folder for the benchmark's results")
    out.mkdir(parents=True, exist_ok=True)
    results_path = out / "results.json"
    rows: list[dict] = []
    if results_path.is_file():
        try:
            saved = json.loads(results_path.read_text())
        except ValueError:
            raise InputError(f"{results_path} is not readable JSON; move it away to start over") from None
        # Settings added since a file was written take their defaults.
        if {**BenchmarkSpec().key(), **saved.get("spec", {})} != spec.key():
            raise InputError(f"{results_path} was made with other settings; use another --out or delete it")
        rows = saved["rows"]
    done = {(r["dish"], r["placement"], r["model"], r["planner"]) for r in rows}
    jobs = []
    for dish_name, base in zip(spec.dishes, dishes):
        for k in range(spec.placements):
            todo = [(m, p) for m in spec.models for p in spec.planners
                    if (base.name, k, m, p) not in done and not (m == "oracle" and p == "paper")]
            if todo:
                jobs.append((dish_name, base, k, todo))

    def keep(row):
        rows.append(row)
        write_json(results_path, {"spec": spec.key(), "rows": rows,
                                  "updated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
        log(_row_text(row))

    if workers == 1 or len(jobs) <= 1:
        for dish_name, base, k, todo in jobs:
            _run_placement(spec, dish_name, base, k, todo, learned, keep)
    else:
        _run_side_by_side(spec, jobs, workers, keep)
    order = {name: n for n, name in enumerate(d.name for d in dishes)}
    return sorted(rows, key=lambda r: (order.get(r["dish"], len(order)), r["placement"],
                                       MODELS.index(r["model"]), PLANNERS.index(r["planner"])))


def _run_placement(spec: BenchmarkSpec, dish_name: str, base: Dish, k: int, todo, learned: dict, keep) -> None:
    """Plan and execute placement ``k`` of a dish with every (model, planner) in ``todo``; ``keep(row)`` each."""
    dish, cloud = placed_cloud(base, dish_name, spec.seed, k, spec.points, benchmark_spacing(learned))
    sponge = benchmark_sponge(learned)
    models = {name: _model(name, dish, learned, sponge) for name in {m for m, _ in todo}}
    for model_name, planner in todo:
        model = models[model_name]
        settings = PlanSettings(planner=planner, target=spec.target, n_sets=spec.n_sets, seed=spec.seed + k,
                                centres=spec.oracle_centres if model_name == "oracle" else spec.centres,
                                yaws_deg=spec.yaws_deg,
                                confidence=None if model_name in ("rigid", "oracle") else spec.confidence,
                                fill_gaps=model_name != "oracle",
                                strokes=spec.strokes and planner != "paper" and model_name != "oracle",
                                stroke_trust=spec.stroke_trust, cover_search=spec.cover_search,
                                out_of_reach=spec.out_of_reach)
        plan = plan_coverage(cloud, model, settings, sponge=sponge)
        wiped = wipe_in_passes(dish, cloud, plan.indices, plan.yaws, replanner(cloud, model, settings, sponge),
                               spec.target, spec.passes, slide=spec.slide or spec.strokes,
                               retries=spec.retries, sponge=sponge,
                               repair=repairer(cloud, model, settings, sponge) if spec.repair else None,
                               reseat=spec.reseat)
        run = wiped.execution
        keep(dict(dish=base.name, placement=k, model=model_name, planner=planner, cloud_points=len(cloud),
                  waypoints=len(run.contact),
                  lower_bound=plan.lower_bound, predicted_coverage=round(plan.coverage, 5),
                  coverage=round(run.coverage, 5), failed_presses=int((~run.converged).sum()),
                  retried_presses=int((run.retries > 0).sum()),
                  path_length_m=round(wiped.planned_path, 4), plan_time_s=plan.timings["total"],
                  execute_time_s=round(run.wall_time, 2),
                  target_used="max" if plan.target_used is None else round(plan.target_used, 5),
                  passes=wiped.passes, first_pass_coverage=round(wiped.coverage_after[0], 5),
                  first_pass_waypoints=int((wiped.pass_of == 0).sum()),
                  first_pass_path_m=round(path_length(cloud.points, wiped.indices[wiped.pass_of == 0]), 4),
                  repair_presses=int(run.repaired.sum()), deferred_presses=int(run.deferred.sum()),
                  kept_slid_in_presses=run.kept_slid_in, moved_presses=int(run.moved.sum())))


_WORKER_MODELS: dict = {}


def _placement_rows(spec: BenchmarkSpec, dish_name: str, k: int, todo) -> list[dict]:
    """``_run_placement`` in a worker process: the dish and the learned models loaded there (once each)."""
    import torch

    torch.set_num_threads(1)  # the workers share the cores
    if spec not in _WORKER_MODELS:
        _WORKER_MODELS.clear()
        _WORKER_MODELS[spec] = _learned_models(spec)
    rows: list[dict] = []
    _run_placement(spec, dish_name, resolve_dish(dish_name, spec.up_axis), k, todo, _WORKER_MODELS[spec], rows.append)
    return rows


def _run_side_by_side(spec: BenchmarkSpec, jobs, workers: int, keep) -> None:
    import concurrent.futures as futures
    import multiprocessing as mp

    pool = futures.ProcessPoolExecutor(min(workers, len(jobs)), mp_context=mp.get_context("spawn"))
    try:
        pending = [pool.submit(_placement_rows, spec, dish_name, k, todo) for dish_name, _, k, todo in jobs]
        for finished in futures.as_completed(pending):
            for row in finished.result():
                keep(row)
    finally:  # on an error or Ctrl-C the rows kept so far stay saved; placements not started are dropped
        pool.shutdown(wait=False, cancel_futures=True)


def _row_text(r: dict) -> str:
    head = f"{r['dish']:12s} #{r['placement']:<2d} {r['model']:6s} {r['planner']:6s}"
    return (f"{head} {r['waypoints']:3d} presses, coverage {r['coverage']:.2%} (predicted "
            f"{r['predicted_coverage']:.2%}), {r['failed_presses']} failed, path {r['path_length_m']:.2f} m, "
            f"plan {r['plan_time_s']:.1f} s")


def aggregate(rows: list[dict]) -> list[dict]:
    """Mean executed coverage, waypoints and path per (dish, model, planner), and over all dishes."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["dish"], r["model"], r["planner"]), []).append(r)
    for r in rows:
        groups.setdefault(("all dishes", r["model"], r["planner"]), []).append(r)
    table = []
    for (dish, model, planner), members in groups.items():
        table.append(dict(
            dish=dish, model=model, planner=planner, runs=len(members),
            coverage=statistics.mean(m["coverage"] for m in members),
            coverage_min=min(m["coverage"] for m in members),
            predicted_coverage=statistics.mean(m["predicted_coverage"] for m in members),
            waypoints=statistics.mean(m["waypoints"] for m in members),
            path_length_m=statistics.mean(m["path_length_m"] for m in members),
            plan_time_s=statistics.median(m["plan_time_s"] for m in members),
            failed_presses=sum(m["failed_presses"] for m in members),
            retried_presses=sum(m.get("retried_presses", 0) for m in members),  # rows from before retries: 0
            reachable_only=sum(m["target_used"] == "max" for m in members),
            wiped_again=sum(m.get("passes", 1) > 1 for m in members),  # rows from before passes: one pass
            repair_presses=statistics.mean(m.get("repair_presses", 0) for m in members),  # before --repair: 0
            kept_slid_in_presses=sum(m.get("kept_slid_in_presses", 0) for m in members),  # rows from before: none
            moved_presses=sum(m.get("moved_presses", 0) for m in members),  # rows from before --retries 3: none
            first_pass_coverage=statistics.mean(m.get("first_pass_coverage", m["coverage"]) for m in members)))
    return table


def markdown_table(table: list[dict]) -> str:
    lines = ["| dish | model | planner | runs | executed coverage % (min) | predicted % | waypoints | path m | "
             "plan s | failed presses (retried) | notes |", "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for e in table:
        notes = []
        if e["reachable_only"]:
            notes.append(f"{e['reachable_only']} plan(s): target out of reach, every reachable point planned")
        if e["wiped_again"]:
            notes.append(f"{e['wiped_again']} run(s) wiped in more than one pass; after the first "
                         f"{e['first_pass_coverage'] * 100:.2f}%")
        if e["repair_presses"]:
            notes.append(f"{e['repair_presses']:.1f} of the waypoints added on the way (--repair)")
        if e["kept_slid_in_presses"]:
            notes.append(f"{e['kept_slid_in_presses']} waypoint(s) kept the sponge as it slid in (--reseat: the fresh "
                         "press failed)")
        note = "; ".join(notes)
        lines.append(
            f"| {e['dish']} | {e['model']} | {e['planner']} | {e['runs']} | {e['coverage'] * 100:.2f} "
            f"({e['coverage_min'] * 100:.1f}) | {e['predicted_coverage'] * 100:.2f} | {e['waypoints']:.1f} | "
            f"{e['path_length_m']:.2f} | {e['plan_time_s']:.1f} | {e['failed_presses']} ({e['retried_presses']}) | "
            f"{note} |")
    return "\n".join(lines) + "\n"


def save_outputs(rows: list[dict], out: str | Path) -> dict:
    """``table.md``, ``summary.json`` and ``coverage_vs_waypoints.png`` from the rows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    table = aggregate(rows)
    (out / "table.md").write_text(markdown_table(table))
    write_json(out / "summary.json", {"table": table})
    fig, ax = plt.subplots(figsize=(7, 5))
    markers = {"paper": "s", "greedy": "^", "ilp": "o"}
    colours = {"local": "#1f77b4", "paper": "#9467bd", "rigid": "#7f7f7f", "oracle": "#2ca02c"}
    for e in table:
        if e["dish"] == "all dishes":
            continue
        ax.scatter(e["waypoints"], e["coverage"] * 100, marker=markers[e["planner"]], c=colours[e["model"]], s=45)
        ax.annotate(e["dish"], (e["waypoints"], e["coverage"] * 100), fontsize=7, xytext=(3, 2),
                    textcoords="offset points")
    for planner in dict.fromkeys(e["planner"] for e in table):
        ax.scatter([], [], marker=markers[planner], c="black", label=f"{planner} planner")
    for model in dict.fromkeys(e["model"] for e in table):
        ax.scatter([], [], marker="o", c=colours[model], label=f"{model} model")
    ax.axhline(98, color="#d62728", lw=0.8, ls="--", label="98% goal")
    low, high = ax.get_ylim()
    ax.set_ylim(low, min(high, 100.5))  # coverage stops at 100%
    ax.set_xlabel("waypoints (mean over placements)")
    ax.set_ylabel("executed coverage (%)")
    ax.set_title("coverage against waypoints, per dish")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "coverage_vs_waypoints.png", dpi=110)
    plt.close(fig)
    return {"table": table}
