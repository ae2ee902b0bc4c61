"""Where presses run: local worker processes or Ray tasks, behind one small interface.

An executor takes ``PressTask``s and hands back finished results in any order; the generator puts
them in order. Workers keep the compiled scene of each dish (and modulus) they have seen, so a
scene is built once per worker, not once per press.
"""

from __future__ import annotations

import concurrent.futures as futures
import dataclasses
import multiprocessing as mp

import numpy as np

from sponge.data.jobs import DishEntry, PressDraw
from sponge.exceptions import InputError


@dataclasses.dataclass(frozen=True)
class PressTask:
    """Everything a worker needs for one press (plain data, cheap to send)."""

    entry: DishEntry
    points: np.ndarray
    normals: np.ndarray
    point_area: float
    draw: PressDraw
    sponge: dict
    sim: dict
    press: dict
    rule: dict


_SCENES: dict = {}


def run_press_task(task: PressTask) -> tuple[str, dict]:
    """Simulate one press; returns (dish key, row of the presses table)."""
    from sponge.data.dataset_file import failure_code
    from sponge.perception.camera import PointCloud
    from sponge.sim.labels import LabelRule
    from sponge.sim.press import PressSpec, press
    from sponge.sim.scene import PressScene, SimSpec
    from sponge.sim.sponge_body import SpongeSpec

    sponge = SpongeSpec.from_dict({**task.sponge, "young": task.draw.young})
    key = (task.entry, sponge)
    if key not in _SCENES:
        if len(_SCENES) > 8:
            _SCENES.clear()
        _SCENES[key] = PressScene(task.entry.build(), sponge, SimSpec(**task.sim))
    cloud = PointCloud(task.points, task.normals, np.zeros(3), task.point_area)
    rule = LabelRule(**{k: v for k, v in task.rule.items() if k != "rule"})
    result = press(_SCENES[key], cloud, task.draw.index, task.draw.yaw,
                   PressSpec(**{**task.press, "force": task.draw.force}), rule)
    zeros = np.zeros_like(result.node_positions)
    row = {
        "job": task.draw.job, "index": task.draw.index, "yaw": task.draw.yaw,
        "target_force": task.draw.force, "net_force": result.net_force, "young": task.draw.young,
        "converged": result.converged, "failure": failure_code(result.failure), "split": task.draw.split,
        "max_penetration": result.max_penetration, "steps": result.steps, "wall_time": result.wall_time,
        "contact": np.packbits(result.contact),
        # Failed presses never become labels: their raw state is not kept (it may hold NaNs).
        "node_positions": (result.node_positions if result.converged else zeros).astype(np.float32),
        "node_force": (np.linalg.norm(result.node_forces, axis=1) if result.converged else zeros[:, 0]).astype(np.float16),
        "tool_rotation": result.tool_rotation.astype(np.float32),
    }
    return task.entry.key, row


class LocalExecutor:
    """A pool of worker processes on this machine."""

    def __init__(self, workers: int):
        if workers < 1:
            raise InputError(f"--workers must be at least 1, got {workers}")
        self.workers = workers
        self._pool = futures.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"))

    def submit(self, task: PressTask):
        return self._pool.submit(run_press_task, task)

    def wait(self, handles, timeout: float):
        done, _ = futures.wait(handles, timeout=timeout, return_when=futures.FIRST_COMPLETED)
        return list(done)

    @staticmethod
    def result(handle):
        return handle.result()

    def close(self):
        self._pool.shutdown(wait=False, cancel_futures=True)


class RayExecutor:
    """Ray tasks on an existing cluster (``address``) or on a local Ray instance (None)."""

    def __init__(self, workers: int, address: str | None = None):
        try:
            import ray
        except ImportError:
            raise InputError("--executor ray needs Ray: pip install 'sponge-planning[ray]'") from None
        self._ray = ray
        if not ray.is_initialized():
            kwargs = dict(include_dashboard=False, log_to_driver=False, logging_level="ERROR")
            if address:
                ray.init(address=address, **kwargs)
            else:
                ray.init(num_cpus=workers, **kwargs)
        self.workers = int(ray.cluster_resources().get("CPU", workers))
        self._remote = ray.remote(num_cpus=1)(run_press_task)

    def submit(self, task: PressTask):
        return self._remote.remote(task)

    def wait(self, handles, timeout: float):
        done, _ = self._ray.wait(list(handles), num_returns=1, timeout=timeout)
        return done

    def result(self, handle):
        return self._ray.get(handle)

    def close(self):
        pass  # the cluster belongs to the user; a local instance ends with the process


def make_executor(kind: str, workers: int, address: str | None = None):
    if kind == "local":
        return LocalExecutor(workers)
    if kind == "ray":
        return RayExecutor(workers, address)
    raise InputError(f"unknown executor {kind!r}; use 'local' or 'ray'")
