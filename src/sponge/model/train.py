"""Training a learned contact model on a contact dataset (CPU), with early stopping on validation F1."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from pathlib import Path

import numpy as np
import torch

from sponge.data import dataset_file
from sponge.data.jobs import SPLIT_NAMES
from sponge.exceptions import InputError
from sponge.model.base import contact_metrics, require_sponge
from sponge.model.heightmap import REACH, local_patch
from sponge.model.nets import LearnedContact, NetConfig, build_net, load_model, local_inputs, paper_inputs
from sponge.model.paper_pointnet import PaperPointNet

TRAIN_POINTS = 512
CHECKPOINT = "checkpoint.pt"  # in the output folder while training runs; a stopped run resumes from it


def file_sha256(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def cloud_spacing(dataset, drop_points: float = 0.0) -> dict:
    """Point spacing (m) of the training dishes' clouds: min, median and max (``perception.density``).

    With ``drop_points`` the sparsest patches trained on had that share of their points fewer: the
    max grows by ``1 / sqrt(1 - drop_points)``.
    """
    code = SPLIT_NAMES.index("train")
    values = [float(np.sqrt(d.point_area)) for d in dataset.dishes.values() if np.any(d.presses["split"] == code)]
    return {"min": min(values), "median": float(np.median(values)), "max": float(max(values) / np.sqrt(1 - drop_points))}


def _arrays(dataset, split: str, config: NetConfig):
    """Padded features, labels and masks of every converged press of a split.

    PointNet local patches are subsampled to ``TRAIN_POINTS`` for training (the per-point network and
    the max-pool do not depend on the count); predictions use the model's ``max_points``. Whole clouds
    (paper model) are subsampled per batch instead (``contact_kept_subsample``).
    """
    feats, labels = [], []
    code = SPLIT_NAMES.index(split)
    for dish in dataset.dishes.values():
        rows = np.flatnonzero(dish.presses["converged"] & (dish.presses["split"] == code))
        if not len(rows):
            continue
        maps = dish.contact_maps()
        for row in rows:
            index, yaw = int(dish.presses["index"][row]), float(dish.presses["yaw"][row])
            if config.heightmap:
                f, crop = local_patch(dish.points, dish.normals, index, yaw, config.grid * config.cell / 2,
                                      config.reach)
                truth = maps[row, crop]
            elif config.arch == "local":
                f, sampled, _, _ = local_inputs(dish.points, dish.normals, index, yaw,
                                                dataclasses.replace(config, max_points=TRAIN_POINTS))
                truth = maps[row, sampled]
            else:
                f, truth = paper_inputs(dish.points, dish.normals, index, yaw, config.coord_scale), maps[row]
            feats.append(f)
            labels.append(truth)
    width = max(len(f) for f in feats)
    x = np.zeros((len(feats), width, config.in_dim), np.float32)
    y = np.zeros((len(feats), width), np.float32)
    m = np.zeros((len(feats), width), bool)
    for i, (f, t) in enumerate(zip(feats, labels)):
        x[i, : len(f)], y[i, : len(f)], m[i, : len(f)] = f, t, True
    return torch.from_numpy(x), torch.from_numpy(y), torch.from_numpy(m)


@torch.no_grad()
def _scores(net, x, m, batch=64):
    return torch.cat([torch.sigmoid(net(x[i:i + batch], m[i:i + batch])) for i in range(0, len(x), batch)])


def mirrored(x: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Each patch at random as is, mirrored in x, in y, or both (half a turn) - the sponge's symmetries."""
    flips = torch.randint(0, 2, (len(x), 2), generator=generator) * 2.0 - 1.0
    sign = torch.ones(len(x), 1, x.shape[-1])
    sign[:, 0, [0, 3]] = flips[:, :1]
    sign[:, 0, [1, 4]] = flips[:, 1:]
    return x * sign


def mirrored_along_x(x: torch.Tensor) -> torch.Tensor:
    """Every patch mirrored along the sponge's long side (x and the normal's x change sign)."""
    sign = torch.ones(x.shape[-1], dtype=x.dtype)
    sign[[0, 3]] = -1.0
    return x * sign


def contact_kept_subsample(x, y, m, count: int, generator: torch.Generator):
    """``count`` random points of each whole-cloud sample, always with its contact point (sin/cos set)."""
    if x.shape[1] <= count:
        return x, y, m
    keys = torch.rand(x.shape[:2], generator=generator) - 2.0 * (x[..., 6:8] != 0).any(dim=-1)
    keep = torch.argsort(keys, dim=1)[:, :count]
    return (torch.gather(x, 1, keep[..., None].expand(-1, -1, x.shape[-1])), torch.gather(y, 1, keep),
            torch.gather(m, 1, keep))


def load_teacher(folder: str | Path, config: NetConfig) -> LearnedContact:
    """A trained model whose probabilities can be read off the student's training patches.

    Both must be height-map models of the same grid: then the teacher runs on exactly the student's
    features, once, before training.
    """
    teacher = load_model(folder)
    same_grid = (teacher.config.grid, teacher.config.cell) == (config.grid, config.cell)
    if not (config.heightmap and teacher.config.heightmap and same_grid):
        kind = teacher.config.backbone if teacher.config.arch == "local" else "paper"
        raise InputError(f"--teacher {str(folder)!r} is a {kind} model; distillation needs a height-map local "
                         "model and student (--arch local --backbone heightmap) with the same grid")
    return teacher


def distillation_targets(teachers, x, m, labels, weight: float) -> torch.Tensor:
    """Per-point targets ``(1 - weight) * label + weight * the teachers' probability`` (0 on padding).

    The probability is the mean over the teachers and over each patch and its mirror image along x.
    The sponge is mirror symmetric; a height map that averages the half turn sees the other two of
    its four symmetries only through training's random flips, so the mirror view is a second opinion
    (the bundled model over both views: F1 +0.003, at twice the work that training pays only once).
    A canonical teacher is mirror invariant: both views give it the same numbers.
    """
    mirror = mirrored_along_x(x)
    soft = sum(_scores(t.inference_net, x, m) + _scores(t.inference_net, mirror, m) for t in teachers)
    soft = soft / (2 * len(teachers)) * m
    return (1 - weight) * labels + weight * soft


def save_checkpoint(path: Path, state: dict) -> None:
    """Write the training state so that a stop at any moment leaves the last whole epoch readable."""
    partial = path.with_name(path.name + ".partial")
    torch.save(state, partial)
    os.replace(partial, path)


def read_checkpoint(path: Path, identity: dict) -> dict | None:
    """The state a stopped run of this training left in ``path`` (None: none), refused if it was another run's."""
    if not path.is_file():
        return None
    try:
        state = torch.load(path, weights_only=True)
        theirs = json.loads(state["identity"])
    except Exception as error:  # noqa: BLE001 - any unreadable file gets the same one-line answer
        raise InputError(f"{str(path)!r} is not a readable training checkpoint ({type(error).__name__}); "
                         "delete it to train afresh") from None
    differ = sorted(k for k in identity.keys() | theirs.keys() if identity.get(k) != theirs.get(k))
    if differ:
        raise InputError(f"{str(path.parent)!r} holds a stopped training run with other settings ({', '.join(differ)}); "
                         f"give the same settings to resume it, another --out, or delete {path.name} to start afresh")
    return state


def default_learning_rate(arch: str, paper_net: str = "qi") -> float:
    """Adam's first learning rate: 2e-3, or Qi et al.'s 1e-3 for their PointNet, which at 2e-3 stayed
    at the all-negative prior for two epochs of ``contact_v5`` (its loss above the labels' entropy)."""
    return 1e-3 if arch == "paper" and paper_net == "qi" else 2e-3


def train(data: str | Path, arch: str = "local", out: str | Path = "model", epochs: int = 60, batch: int = 32,
          lr: float | None = None, patience: int = 10, seed: int = 0, max_minutes: float | None = None,
          log=print, command: list[str] | None = None, init: str | Path | None = None,
          backbone: str = "heightmap", symmetry: str = "average", teacher: str | Path | list | None = None,
          teacher_weight: float = 0.5, drop_points: float = 0.0, paper_net: str = "qi") -> LearnedContact:
    """Train, keep the epoch with the best validation F1, tune the threshold on validation, save.

    ``init`` starts from a trained model folder's weights (same architecture) to train further; a
    height-map model may be of another sponge (its weights then start a model for this dataset's).
    ``teacher`` (a trained model folder, or several) distils it: each training point's target mixes
    its label with the teachers' probability (``distillation_targets``), ``teacher_weight`` of the
    latter. Validation always scores the labels.
    ``drop_points`` (height map only): each training patch loses a random share of its points, up to
    this, as if its cloud were sparser; the card's spacing range grows to match.
    ``paper_net`` (paper model): "qi", Qi et al.'s PointNet segmentation network, or "compact".
    ``lr`` defaults to ``default_learning_rate``.
    After every epoch the whole training state (weights, optimiser, schedule, random generators,
    best epoch so far) is written to ``out/checkpoint.pt``; a run stopped on the way and started
    again with the same settings goes on from its last whole epoch and ends with the same weights
    as a run that was never stopped (``max_minutes`` counts the training time of both runs; it may
    be raised to go on). The checkpoint is removed once the model is saved.
    Returns the trained model (also written to ``out`` with its model card).
    """
    if not 0.0 <= teacher_weight <= 1.0:
        raise InputError(f"the teacher's weight must be in [0, 1], got {teacher_weight}")
    if not 0.0 <= drop_points <= 0.9:
        raise InputError(f"the share of points to drop must be in [0, 0.9], got {drop_points}")
    teachers = [] if teacher is None else [str(teacher)] if isinstance(teacher, (str, Path)) else [str(t) for t in teacher]
    lr = default_learning_rate(arch, paper_net) if lr is None else lr
    data_sha256 = file_sha256(data)
    identity = {"data_sha256": data_sha256, "arch": arch, "backbone": backbone, "symmetry": symmetry,
                **({"paper_net": paper_net} if arch == "paper" else {}),  # local runs' checkpoints as before
                "epochs": epochs, "batch": batch, "lr": lr, "patience": patience, "seed": seed,
                "init": str(init) if init is not None else None, "teacher": teachers or None,
                "teacher_weight": teacher_weight, "drop_points": drop_points}
    checkpoint_path = Path(out) / CHECKPOINT
    resumed = read_checkpoint(checkpoint_path, identity)  # refuses another run's before any work
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    generator = torch.Generator().manual_seed(seed)
    config = NetConfig(arch=arch, backbone=backbone, symmetry=symmetry, paper_net=paper_net)
    net = build_net(config, seed)  # refuses an unknown architecture before the data is read
    if drop_points and not config.heightmap:
        raise InputError("--drop-points is for height-map local models (--arch local --backbone heightmap)")
    start = load_model(init) if init is not None else None
    if start is not None and start.config.arch != arch:
        raise InputError(f"--init model is a {start.config.arch!r} model, not {arch!r}")
    dataset = dataset_file.load(data)
    size = tuple(dataset.settings["sponge"]["size"])
    if start is not None:
        config, net = dataclasses.replace(start.config, threshold=0.5), start.net
        if tuple(start.sponge.size) != size:
            # A height map's convolutions and head do not depend on the grid's size: the weights carry
            # over to the patch and reach of this dataset's sponge.
            if not config.heightmap:
                require_sponge(start, size, "the --init model",
                               "give a --init model of this sponge or a height-map one")
            config = dataclasses.replace(config, reach=REACH, grid=NetConfig.grid).for_sponge(size)
            net = build_net(config, seed)
            net.load_state_dict(start.net.state_dict())
    elif (fitted := config.for_sponge(size)) != config:  # a patch and reach that fit this dataset's sponge
        config, net = fitted, build_net(fitted, seed)
    tutors = [load_teacher(folder, config) for folder in teachers]
    for tutor in tutors:
        require_sponge(tutor, size, "the --teacher model", "give a --teacher model of this sponge")
    x_train, y_train, m_train = _arrays(dataset, "train", config)
    x_val, y_val, m_val = _arrays(dataset, "val", config)
    net_name = config.backbone if arch == "local" else f"{config.paper_net} pointnet"
    log(f"train {arch} ({net_name}): {len(x_train)} training and "
        f"{len(x_val)} validation presses, {x_train.shape[1]} points each, "
        f"positives {float(y_train[m_train].mean()):.3f}")
    if tutors:
        y_train = distillation_targets(tutors, x_train, m_train, y_train, teacher_weight)
        log(f"targets: {1 - teacher_weight:g} x label + {teacher_weight:g} x the mean probability of "
            f"{', '.join(teachers)} over each patch and its mirror image")
    optimiser = torch.optim.Adam(net.parameters(), lr=lr)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, T_max=epochs, eta_min=lr / 20)
    loss_fn = torch.nn.BCEWithLogitsLoss(reduction="none")
    best = (-1.0, None, 0)
    history, first, earlier_s, finished, resumes = [], 1, 0.0, False, []
    if resumed is not None:
        net.load_state_dict(resumed["net"])
        optimiser.load_state_dict(resumed["optimiser"])
        schedule.load_state_dict(resumed["schedule"])
        best = (resumed["best_f1"], resumed["best_state"], resumed["best_epoch"])
        history, earlier_s = json.loads(resumed["history"]), resumed["elapsed_s"]
        rng.bit_generator.state = json.loads(resumed["numpy_rng"])
        generator.set_state(resumed["generator"])
        torch.set_rng_state(resumed["torch_rng"])
        first, finished = resumed["epoch"] + 1, resumed["finished"]
        resumes = [*json.loads(resumed["resumes"]), resumed["epoch"]]
        log(f"resuming from {checkpoint_path} after epoch {resumed['epoch']} "
            f"(best validation F1 {best[0]:.4f} at epoch {best[2]})")
    checkpoint_path.parent.mkdir(parents=True, exist_ok=True)
    began = time.perf_counter() - earlier_s
    for epoch in range(first, epochs + 1):
        if finished:
            break
        net.train()
        order = rng.permutation(len(x_train))
        total = 0.0
        for start in range(0, len(order), batch):
            idx = torch.from_numpy(order[start:start + batch])
            x, y, m = x_train[idx], y_train[idx], m_train[idx]
            if config.heightmap and config.symmetry != "canonical":  # a canonical net is mirror invariant
                x = mirrored(x, generator)
            elif arch == "paper":  # a PointNet's max-pool barely depends on the point count
                x, y, m = contact_kept_subsample(x, y, m, TRAIN_POINTS, generator)
            if drop_points:  # a sparser cloud: each patch without a random share of its points
                share = torch.rand(len(m), 1, generator=generator) * drop_points
                m = m & (torch.rand(m.shape, generator=generator) >= share)
            loss = (loss_fn(net(x, m), y) * m).sum() / m.sum()
            if isinstance(net, PaperPointNet):
                loss = loss + net.regularisation()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += float(loss.detach()) * len(idx)
        schedule.step()
        net.eval()
        scores = _scores(net, x_val, m_val, config.predict_batch)
        val = contact_metrics((scores >= 0.5)[m_val].numpy()[None], y_val[m_val].numpy().astype(bool)[None])
        history.append({"epoch": epoch, "loss": total / len(order), "val_f1": val["f1"]})
        log(f"epoch {epoch:3d}  loss {total / len(order):.4f}  val F1 {val['f1']:.4f}  IoU {val['iou']:.4f}  "
            f"{time.perf_counter() - began:.0f} s")
        if val["f1"] > best[0]:
            best = (val["f1"], {k: v.clone() for k, v in net.state_dict().items()}, epoch)
        elif epoch - best[2] >= patience:
            log(f"early stop: no better validation F1 for {patience} epochs")
            finished = True
        if not finished and max_minutes and time.perf_counter() - began > 60 * max_minutes:
            log(f"time limit of {max_minutes} min reached")
            finished = True
        save_checkpoint(checkpoint_path, {
            "identity": json.dumps(identity), "epoch": epoch, "finished": finished or epoch == epochs,
            "net": net.state_dict(), "optimiser": optimiser.state_dict(), "schedule": schedule.state_dict(),
            "best_f1": best[0], "best_state": best[1], "best_epoch": best[2], "history": json.dumps(history),
            "elapsed_s": time.perf_counter() - began, "numpy_rng": json.dumps(rng.bit_generator.state),
            "generator": generator.get_state(), "torch_rng": torch.get_rng_state(), "resumes": json.dumps(resumes)})
    net.load_state_dict(best[1])
    net.eval()
    scores = _scores(net, x_val, m_val, config.predict_batch)[m_val].numpy()
    truth = y_val[m_val].numpy().astype(bool)
    thresholds = np.linspace(0.2, 0.8, 25)
    f1s = [contact_metrics((scores >= t)[None], truth[None])["f1"] for t in thresholds]
    threshold = float(thresholds[int(np.argmax(f1s))])
    config = dataclasses.replace(config, threshold=threshold)
    card = {
        "arch": arch,
        "dataset": str(Path(data).name),
        "dataset_sha256": data_sha256,
        "dataset_identity": dataset.identity,
        "sponge": dataset.settings["sponge"],
        "label_rule": dataset.settings["label_rule"],
        "cloud_spacing_m": cloud_spacing(dataset, drop_points),
        "seed": seed,
        "epochs_run": len(history),
        "best_epoch": best[2],
        "train_presses": len(x_train),
        "val_presses": len(x_val),
        "val_f1_at_threshold": float(max(f1s)),
        "threshold": threshold,
        "train_minutes": round((time.perf_counter() - began) / 60, 2),
        "history": history,
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "command": command or [],
        "init": str(init) if init is not None else None,
        "resumed_after_epochs": resumes,
        "teacher": teachers or None,
        "teacher_weight": teacher_weight if teachers else None,
        "settings": {"epochs": epochs, "batch": batch, "lr": lr, "patience": patience, "max_minutes": max_minutes,
                     "train_points": TRAIN_POINTS, "drop_points": drop_points},
    }
    model = LearnedContact(net, config, card)  # the card first: it gives the model its sponge and spacing
    model.save(out, card)
    checkpoint_path.unlink(missing_ok=True)
    log(f"best epoch {best[2]}: validation F1 {max(f1s):.4f} at threshold {threshold:.3f}; saved to {out}")
    return model
