"""`sponge generate`: simulate presses on many dishes into one dataset file, resumably.

Each dish gets jobs 0, 1, 2, ... (deterministic draws, see ``jobs.py``); a dish is done when a
prefix of its jobs 0..J is complete and holds the requested number of converged presses, and only
that prefix is kept. Jobs run ahead on the workers and finish in any order, but the kept presses
are the same for any number of workers and either executor.

Safety: the file is rewritten whole and atomically every ``save_every`` seconds (see
``dataset_file.save``). A SIGKILL loses at most the presses simulated since the last save, and a
rerun of the same command redoes exactly those: never a duplicate or a half-written press.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from sponge.data import dataset_file
from sponge.data.dataset_file import ContactDataset, DishRecord, empty_presses
from sponge.data.executors import PressTask, make_executor
from sponge.data.jobs import DishEntry, draw_press
from sponge.exceptions import InputError
from sponge.perception.camera import CameraSpec, capture
from sponge.sim.labels import LabelRule
from sponge.sim.press import PressSpec
from sponge.sim.scene import SimSpec
from sponge.sim.sponge_body import SpongeSpec

MAX_ATTEMPTS_FACTOR = 4  # give up on a dish after this many attempts per wanted press


@dataclasses.dataclass(frozen=True)
class GenerateConfig:
    """Settings that define a dataset (a rerun into the same file must repeat them)."""

    sponge: SpongeSpec = SpongeSpec()
    sim: SimSpec = SimSpec()
    press: PressSpec = PressSpec()
    rule: LabelRule = LabelRule()
    camera: CameraSpec = CameraSpec()
    n_points: int = 2048
    force_range: tuple[float, float] | None = None
    young_range: tuple[float, float] | None = None

    def settings(self) -> dict:
        return {
            "sponge": self.sponge.to_dict(),
            "sim": self.sim.to_dict(),
            "press": self.press.to_dict(),
            "label_rule": self.rule.to_dict(),
            "camera": dataclasses.asdict(self.camera),
            "n_points": self.n_points,
            "force_range": list(self.force_range) if self.force_range else None,
            "young_range": list(self.young_range) if self.young_range else None,
        }


def _normalised(settings: dict) -> dict:
    return json.loads(json.dumps(settings, sort_keys=True))


def _check_compatible(existing: ContactDataset, settings: dict, seed: int, path: Path) -> None:
    old = _normalised(existing.settings)
    new = _normalised(settings)
    differs = [k for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]
    if differs:
        detail = "; ".join(f"{k}: file {old.get(k)} vs now {new.get(k)}" for k in differs)
        raise InputError(f"{str(path)!r} was generated with other settings ({detail}); "
                         "rerun with the same settings or write to a new file")
    if int(existing.attrs["seed"]) != seed:
        raise InputError(f"{str(path)!r} was generated with --seed {int(existing.attrs['seed'])}, not {seed}; "
                         "rerun with the same seed or write to a new file")


class _DishState:
    """Bookkeeping of one dish during generation."""

    def __init__(self, record: DishRecord):
        self.record = record
        self.rows = {int(j): {name: values[i] for name, values in record.presses.items()}
                     for i, j in enumerate(record.presses["job"])}
        self.inflight: set[int] = set()

    @property
    def target(self) -> int:
        return self.record.target_presses

    def converged(self) -> int:
        return sum(bool(r["converged"]) for r in self.rows.values())

    def prefix_end(self) -> int | None:
        """Smallest J with jobs 0..J all done holding ``target`` converged presses, else None."""
        count = 0
        for job in range(len(self.rows) + 1):
            row = self.rows.get(job)
            if row is None:
                return None
            count += bool(row["converged"])
            if count >= self.target:
                return job
        return None

    def done(self) -> bool:
        return self.prefix_end() is not None or self.exhausted()

    def exhausted(self) -> bool:
        return len(self.rows) >= MAX_ATTEMPTS_FACTOR * self.target + 20

    def wanted(self) -> int:
        """How many more jobs to start now: enough to reach the target at the observed success rate."""
        if self.done():
            return 0
        rate = max((self.converged() + 1) / (len(self.rows) + 1), 0.25)
        expected = self.converged() + rate * len(self.inflight)
        return max(0, int(np.ceil((self.target - expected) / rate)))

    def next_jobs(self, count: int) -> list[int]:
        jobs, job = [], 0
        while len(jobs) < count:
            if job not in self.rows and job not in self.inflight:
                jobs.append(job)
            job += 1
        return jobs

    def flush(self, trim: bool) -> None:
        """Write the rows back into the record, ordered by job (trimmed to the prefix when done)."""
        end = self.prefix_end() if trim else None
        jobs = sorted(j for j in self.rows if end is None or j <= end)
        presses = {name: np.stack([np.asarray(self.rows[j][name]) for j in jobs]).astype(values.dtype)
                   if jobs else values[:0] for name, values in self.record.presses.items()}
        self.record.presses = presses


def _new_record(entry: DishEntry, target: int, config: GenerateConfig) -> DishRecord:
    dish = entry.build()
    cloud = capture(dish, n_points=config.n_points, camera=config.camera)
    # The file stores clouds as float32; presses must see the cloud a resumed run will read back.
    as_stored = lambda a: a.astype(np.float32).astype(np.float64)  # noqa: E731
    return DishRecord(
        key=entry.key, role=entry.role, source=dish.source, name=dish.name, target_presses=target,
        points=as_stored(cloud.points), normals=as_stored(cloud.normals), point_area=cloud.point_area,
        camera_position=cloud.camera_position,
        presses=empty_presses(config.n_points, int(np.prod(config.sponge.count))),
    )


def generate(
    path: str | Path,
    dishes: list[tuple[DishEntry, int]],
    seed: int = 0,
    config: GenerateConfig = GenerateConfig(),
    workers: int = 2,
    executor: str = "local",
    ray_address: str | None = None,
    save_every: float = 30.0,
    command: list[str] | None = None,
    progress: bool = True,
) -> ContactDataset:
    """Generate (or resume) a dataset.

    Args:
        path: The HDF5 file. An existing sponge dataset with the same settings and seed is resumed;
            anything else at that path is refused, never overwritten.
        dishes: (dish entry, converged presses wanted) pairs.
        seed: Master seed of every draw.
        config: Sponge, physics, labels, camera and draw ranges.
        workers: Worker processes (local executor) or CPUs of a local Ray instance.
        executor: "local" or "ray".
        ray_address: Address of an existing Ray cluster.
        save_every: Seconds between atomic saves.
        command: The command line, recorded in the file.
        progress: Show a live progress bar.

    Returns:
        The finished dataset (also saved at ``path``).
    """
    path = Path(path)
    settings = config.settings()
    stale = path.with_name(path.name + ".tmp")
    if path.exists():
        dataset = dataset_file.load(path)  # refuses foreign and corrupt files
        _check_compatible(dataset, settings, seed, path)
    else:
        if not path.parent.exists():
            raise InputError(f"folder {str(path.parent)!r} for --out does not exist")
        dataset = ContactDataset(attrs=dataset_file.new_attrs(settings, seed, command or []), dishes={})
    if stale.exists():
        stale.unlink()  # a save that was killed half-way

    states: dict[str, _DishState] = {}
    entries: dict[str, DishEntry] = {}
    added = []
    for entry, target in dishes:
        record = dataset.dishes.get(entry.key)
        if record is None:
            record = _new_record(entry, target, config)
            dataset.dishes[entry.key] = record
            added.append(entry.key)
        else:
            fresh_source = entry.build().source
            if json.dumps(record.source, sort_keys=True) != json.dumps(fresh_source, sort_keys=True):
                raise InputError(f"dish {entry.key!r} in {str(path)!r} was made from another source "
                                 f"({record.source} vs {fresh_source}); write to a new file")
            record.target_presses = max(record.target_presses, target)
        states[entry.key] = _DishState(record)
        entries[entry.key] = entry
    # A dish an earlier run added but never pressed, that this command no longer names, is dropped:
    # a spec cut back before those dishes started leaves no empty dishes in the file.
    dropped = [key for key, record in dataset.dishes.items() if key not in entries and record.count == 0]
    for key in dropped:
        del dataset.dishes[key]
    if (added or dropped) and path.exists():  # the file changes: say by which command, beside the one that made it
        change = {"added": added} if added else {}
        change.update({"dropped": dropped} if dropped else {})
        dataset.attrs["extensions"] = json.dumps(json.loads(dataset.attrs.get("extensions", "[]")) + [
            {"at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "command": command or [], **change}])
    dataset_file.save(dataset, path)

    pool = make_executor(executor, workers, ray_address)
    handles: dict = {}
    began = time.perf_counter()
    last_save = began
    simulated = failed = 0
    bar = _Progress(enabled=progress, total=sum(min(s.converged(), s.target) for s in states.values()),
                    target=sum(s.target for s in states.values()))
    try:
        while True:
            capacity = 2 * pool.workers + 2 - len(handles)
            for key, state in states.items():
                if capacity <= 0:
                    break
                for job in state.next_jobs(min(state.wanted(), capacity)):
                    draw = draw_press(seed, key, state.record.role, job, config.n_points, config.force_range,
                                      config.young_range, config.press.force, config.sponge.young)
                    record = state.record
                    task = PressTask(entries[key], record.points, record.normals, record.point_area, draw,
                                     config.sponge.to_dict(), config.sim.to_dict(), config.press.to_dict(),
                                     config.rule.to_dict())
                    handles[pool.submit(task)] = (key, job)
                    state.inflight.add(job)
                    capacity -= 1
            if not handles:
                break
            for handle in pool.wait(list(handles), timeout=1.0):
                key, job = handles.pop(handle)
                state = states[key]
                state.inflight.discard(job)
                _, row = pool.result(handle)
                before = min(state.converged(), state.target)
                state.rows[job] = row
                simulated += 1
                failed += not row["converged"]
                bar.update(min(state.converged(), state.target) - before, simulated, failed, began)
            if time.perf_counter() - last_save > save_every:
                for state in states.values():
                    state.flush(trim=False)
                dataset_file.save(dataset, path)
                last_save = time.perf_counter()
    finally:
        pool.close()
        bar.close()
        for state in states.values():
            state.flush(trim=True)
        dataset_file.save(dataset, path)
    short = [k for k, s in states.items() if s.exhausted() and s.prefix_end() is None]
    if short:
        print(f"sponge: warning: gave up on {', '.join(short)} after {MAX_ATTEMPTS_FACTOR}x the wanted presses "
              "(too many failures there)")
    return dataset


class _Progress:
    """Progress: converged presses toward the target, failures, presses/min, ETA.

    A live rich bar on a terminal; a line every 30 s otherwise (logs of background runs).
    """

    def __init__(self, enabled: bool, total: int, target: int):
        import sys

        self.enabled = enabled
        self.live = enabled and sys.stderr.isatty()
        self.done, self.target = total, target
        self._last_line = time.perf_counter()
        if not self.live:
            return
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self._progress = Progress(
            TextColumn("[bold]generate"), BarColumn(), MofNCompleteColumn(), TextColumn("converged"),
            TextColumn("{task.fields[failed]} failed"), TextColumn("{task.fields[rate]} presses/min"),
            TextColumn("ETA"), TimeRemainingColumn(),
        )
        self._progress.start()
        self._task = self._progress.add_task("generate", total=target, completed=total, failed=0, rate="-")

    def update(self, advance: int, simulated: int, failed: int, began: float) -> None:
        if not self.enabled:
            return
        self.done += advance
        now = time.perf_counter()
        rate = simulated / max((now - began) / 60, 1e-9)
        if self.live:
            self._progress.update(self._task, advance=advance, failed=failed, rate=f"{rate:.1f}")
        elif now - self._last_line > 30:
            import sys

            converged_rate = (simulated - failed) / max((now - began) / 60, 1e-9)
            eta = (self.target - self.done) / max(converged_rate, 1e-9)
            print(f"generate: {self.done}/{self.target} converged, {failed} failed, {rate:.1f} presses/min, "
                  f"ETA {eta:.0f} min", file=sys.stderr, flush=True)
            self._last_line = now

    def close(self) -> None:
        if self.live:
            self._progress.stop()
