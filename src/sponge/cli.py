"""The ``sponge`` command. Thin: it parses arguments, calls the library and prints."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from sponge.exceptions import SpongeError


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2, no usage dump
        self.exit(2, f"sponge: error: {message} (see '{self.prog} --help')\n")


def _floats(text: str, count: int | None, what: str) -> list[float]:
    """``count`` finite comma-separated numbers (None: one or more)."""
    try:
        values = [float(p) for p in text.split(",")]
    except ValueError:
        values = []
    if not values or (count is not None and len(values) != count) or not all(math.isfinite(v) for v in values):
        how_many = "one or more" if count is None else str(count)
        raise SpongeError(f"{what} must be {how_many} finite comma-separated numbers, got {text!r}")
    return values


def _finite(value: float, what: str) -> float:
    if not math.isfinite(value):
        raise SpongeError(f"{what} must be a finite number, got {value}")
    return value


def _yaws(text: str) -> tuple[float, ...]:
    """``--yaws``: any number of finite comma-separated degrees."""
    return tuple(_floats(text, None, "--yaws (degrees)"))


def _positive(value: float, what: str, unit: str) -> float:
    if not (_finite(value, what) > 0):
        raise SpongeError(f"{what} must be positive ({unit}), got {value}")
    return value


def _sponge(args):
    """The sponge of ``--sponge-size`` and ``--young`` (the default 11.2 x 7.8 x 1.8 cm, 3e4 Pa sponge without them)."""
    from sponge.sim.sponge_body import SpongeSpec

    young = SpongeSpec().young if args.young is None else _positive(args.young, "--young (Young's modulus)", "Pa")
    if args.sponge_size is None:
        return SpongeSpec(young=young)
    return SpongeSpec.of_size(_floats(args.sponge_size, 3, "--sponge-size"), young)


def _not_negative(value: float, what: str, unit: str) -> float:
    if not (_finite(value, what) >= 0):
        raise SpongeError(f"{what} must be zero or positive ({unit}), got {value}")
    return value


def _creatable(path: Path, option: str, given: str) -> None:
    """``path`` exists as a folder or can be made: its nearest existing ancestor is a writable folder."""
    import os

    ancestor = path.absolute()
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise SpongeError(f"{option} {given!r} cannot be written: {str(ancestor)!r} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise SpongeError(f"{option} {given!r} cannot be written: no permission to write in {str(ancestor)!r}")


def _out_folder(given: str, option: str, contents: str) -> Path:
    """An output folder, checked before any work: not a file, and creatable."""
    folder = Path(given)
    if folder.exists() and not folder.is_dir():
        raise SpongeError(f"{option} {given!r} is a file; give a folder for {contents}")
    _creatable(folder, option, given)
    return folder


def _out_file(given: str | None, option: str) -> str | None:
    """An output file (None passes), checked before any work: not a folder, and its folder creatable."""
    if given is not None:
        if Path(given).is_dir():
            raise SpongeError(f"{option} {given!r} is a folder; give a file name")
        _creatable(Path(given).parent, option, given)
    return given


def _seed(value: int) -> int:
    if not 0 <= value < 2**32:  # what every generator takes (numpy, torch, the HDF5 attributes)
        raise SpongeError(f"--seed must be a whole number from 0 to {2**32 - 1}, got {value}")
    return value


def _points(value: int) -> int:
    if value < 16:
        raise SpongeError(f"--points must be at least 16, got {value}")
    return value


def cmd_press(args) -> int:
    import numpy as np

    from sponge.geometry.mesh_io import resolve_dish
    from sponge.perception.camera import capture
    from sponge.sim.press import PressSpec, press
    from sponge.sim.scene import PressScene

    yaw = _finite(args.yaw, "--yaw")
    force = _positive(args.force, "--force", "newtons")
    sponge = _sponge(args)
    _out_file(args.png, "--png")
    dish = resolve_dish(args.dish, args.up_axis)
    cloud = capture(dish, n_points=_points(args.points))
    if args.at is not None:
        index = cloud.nearest(_floats(args.at, 3, "--at"))
    else:
        index = args.index
        if not 0 <= index < len(cloud):
            raise SpongeError(f"--index {index} is off the cloud; use 0..{len(cloud) - 1}")
    scene = PressScene(dish, sponge)
    result = press(scene, cloud, index, np.radians(yaw), PressSpec(force=force))
    if args.png:
        from sponge.viz.press_png import save_press_png

        save_press_png(args.png, cloud, result, title=f"{dish.name}: point {index}, yaw {yaw:g} deg, "
                       f"{result.net_force:.2f} N, {result.contact_area(cloud) * 1e4:.1f} cm^2")
    summary = result.summary(cloud)
    summary.update(dish=dish.name, point=cloud.points[index].round(5).tolist(), young=sponge.young)
    if args.json:
        print(json.dumps(summary))
    else:
        state = "converged" if result.converged else f"FAILED: {result.failure}"
        print(f"{dish.name} point {index} {summary['point']} yaw {yaw:g} deg: {state}")
        print(f"  net force {summary['net_force']:.2f} N (target {force:g}), contact {summary['contact_points']} "
              f"points = {summary['contact_area_cm2']:.1f} cm^2, max penetration "
              f"{summary['max_penetration_mm']:.2f} mm, {summary['steps']} steps, {summary['wall_time_s']:.2f} s")
    return 0 if result.converged else 1


def _range(text: str | None, what: str, positive: bool = True):
    if text is None:
        return None
    lo, hi = _floats(text, 2, what)
    if not lo < hi or (positive and lo <= 0):
        raise SpongeError(f"{what} must be LOW,HIGH with 0 < LOW < HIGH, got {text!r}")
    return (lo, hi)


def cmd_generate(args) -> int:
    from sponge.data import dataset_file
    from sponge.data.generate import GenerateConfig, generate
    from sponge.data.jobs import HELDOUT, TRAIN, parse_dish_spec
    from sponge.sim.press import PressSpec

    if args.presses < 1 or args.heldout_presses < 1:
        raise SpongeError("--presses and --heldout-presses must be at least 1")
    if args.young is not None and args.young_range is not None:
        raise SpongeError("give --young (one modulus) or --young-range (drawn per press), not both")
    config = GenerateConfig(
        sponge=_sponge(args),
        press=PressSpec(force=_positive(args.force, "--force", "newtons")),
        n_points=_points(args.points),
        force_range=_range(args.force_range, "--force-range"),
        young_range=_range(args.young_range, "--young-range"),
    )
    _seed(args.seed)
    _positive(args.save_every, "--save-every", "seconds")
    _out_file(args.out, "--out")
    dishes = [(e, args.presses) for e in parse_dish_spec(args.dishes, args.seed, TRAIN, args.up_axis)]
    if args.heldout:
        dishes += [(e, args.heldout_presses) for e in parse_dish_spec(args.heldout, args.seed, HELDOUT, args.up_axis)]
    dataset = generate(args.out, dishes, seed=args.seed, config=config, workers=args.workers,
                       executor=args.executor, ray_address=args.ray_address, save_every=args.save_every,
                       command=["sponge", *sys.argv[1:]],
                       progress=not args.quiet)
    info = dataset_file.summary(dataset)
    print(f"{args.out}: {info['dishes']} dishes, {info['presses']} presses, {info['converged']} converged, "
          f"{info['failed']} failed ({info['failure_rate']:.1%})")
    return 0


def cmd_dataset_info(args) -> int:
    from sponge.data import dataset_file

    _out_file(args.png, "--png")
    dataset = dataset_file.load(args.file)
    info = dataset_file.summary(dataset)
    if args.png:
        from sponge.viz.dataset_png import save_dataset_png

        save_dataset_png(args.png, dataset)
    if args.json:
        print(json.dumps(info))
        return 0
    print(f"{args.file}: {info['dishes']} dishes, {info['presses']} presses, {info['converged']} converged, "
          f"{info['failed']} failed ({info['failure_rate']:.1%}), positive labels {info['positive_fraction']}")
    print(f"  seed {info['seed']}, sponge-planning {info['package_version']}, created {info['created']}")
    sponge = info["settings"]["sponge"]
    print(f"  sponge {sponge['size']} m, E {sponge['young']:g} Pa, nu {sponge['poisson']}, grid {sponge['count']}, "
          f"holder {sponge['holder']}; label rule {info['settings']['label_rule']}")
    for key, dish in info["per_dish"].items():
        failures = ", ".join(f"{n} {k}" for k, n in dish["failures"].items()) or "none"
        print(f"  {key:24s} {dish['role']:8s} {dish['converged']:5d} converged / {dish['presses']:5d} "
              f"(failures: {failures}); mean contact {dish['mean_contact_points']} points; splits {dish['splits']}")
    return 0


def cmd_train(args) -> int:
    from sponge.model.heightmap import SYMMETRIES
    from sponge.model.nets import ARCHS, BACKBONES, PAPER_NETS
    from sponge.model.train import train

    if args.arch not in ARCHS:
        raise SpongeError(f"unknown --arch {args.arch!r}; use one of {', '.join(ARCHS)}")
    if args.backbone not in BACKBONES:
        raise SpongeError(f"unknown --backbone {args.backbone!r}; use one of {', '.join(BACKBONES)}")
    if args.symmetry not in SYMMETRIES:
        raise SpongeError(f"unknown --symmetry {args.symmetry!r}; use one of {', '.join(SYMMETRIES)}")
    if args.paper_net not in PAPER_NETS:
        raise SpongeError(f"unknown --paper-net {args.paper_net!r}; use one of {', '.join(PAPER_NETS)}")
    if args.epochs < 1 or args.batch < 1:
        raise SpongeError("--epochs and --batch must be at least 1")
    if args.patience < 1:
        raise SpongeError(f"--patience must be at least 1 epoch, got {args.patience}")
    if args.lr is not None:
        _positive(args.lr, "--lr (learning rate)", "e.g. 2e-3")
    if args.max_minutes is not None:
        _positive(args.max_minutes, "--max-minutes", "minutes")
    _seed(args.seed)
    _out_folder(args.out, "--out", "model.pt and card.json")
    train(args.data, arch=args.arch, out=args.out, epochs=args.epochs, batch=args.batch, lr=args.lr,
          patience=args.patience, seed=args.seed, max_minutes=args.max_minutes, command=["sponge", *sys.argv[1:]],
          init=args.init, backbone=args.backbone, symmetry=args.symmetry, teacher=args.teacher,
          teacher_weight=args.teacher_weight, drop_points=args.drop_points, paper_net=args.paper_net)
    return 0


def resolve_model(name: str, sponge=None):
    """A contact model by name: "default" (bundled), "rigid", or a trained model folder."""
    from sponge.model.nets import load_model
    from sponge.model.rigid import RigidFootprint

    if name == "rigid":
        return RigidFootprint() if sponge is None else RigidFootprint(sponge)
    return load_model(name)


def cmd_evaluate_model(args) -> int:
    from sponge.data import dataset_file
    from sponge.model.base import require_sponge
    from sponge.model.evaluate import evaluate
    from sponge.sim.sponge_body import SpongeSpec

    dataset = dataset_file.load(args.data)
    sponge = SpongeSpec.from_dict(dataset.settings["sponge"])
    model = resolve_model(args.model, sponge)  # the rigid footprint of the dataset's sponge
    require_sponge(model, sponge.size, "the model", "evaluate it on a dataset of its sponge")
    trained_here = getattr(model, "card", {}).get("dataset_identity") == dataset.identity
    result = evaluate(model, dataset, use_splits=trained_here or args.model == "rigid", posed=not args.no_posed)
    result["protocol"] = "test split + held-out dishes" if (trained_here or args.model == "rigid") else \
        "every converged press (the model was not trained on this file)"
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{model.name} on {args.data} ({result['protocol']}):")
    for name in ("seen", "heldout", "posed"):
        if name in result:
            m = result[name]
            print(f"  {name:8s} F1 {m['f1']:.4f}  IoU {m['iou']:.4f}  precision {m['precision']:.4f}  "
                  f"recall {m['recall']:.4f}  ({m['maps']} cells)")
    for key, m in result["per_dish"].items():
        print(f"    {key:24s} {m['role']:8s} F1 {m['f1']:.4f}  IoU {m['iou']:.4f}" +
              (f"  posed F1 {m['posed_f1']:.4f}" if "posed_f1" in m else ""))
    return 0


def _target(text: str):
    if text == "max":
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value <= 1:
        raise SpongeError(f"--target must be a coverage fraction in (0, 1] or 'max', got {text!r}")
    return value


def _model_record(name: str, model) -> dict:
    card = getattr(model, "card", {}) or {}
    return {"name": model.name, "path": name, "arch": card.get("net", {}).get("arch", model.name),
            "dataset": card.get("dataset"), "threshold": float(model.threshold)}


def cmd_plan(args) -> int:
    import dataclasses

    from sponge.geometry.dishes import place_dish
    from sponge.perception.camera import look, sees_enough
    from sponge.plan.plan_file import plan_record
    from sponge.plan.planner import PLANNERS, PlanSettings, plan_coverage
    from sponge.sim.press import PressSpec

    if args.planner not in PLANNERS:
        raise SpongeError(f"unknown --planner {args.planner!r}; use one of {', '.join(PLANNERS)}")
    if (args.dish is None) == (args.cloud is None):
        raise SpongeError("give exactly one of --dish NAME|MESH and --cloud FILE")
    if args.dish is not None and (args.crop or args.camera_pos or args.segmented or args.intrinsics):
        raise SpongeError("--crop, --camera-pos, --intrinsics and --segmented describe a --cloud file; a --dish is "
                          "seen by the built-in camera")
    if args.segmented and args.intrinsics:
        raise SpongeError("--segmented takes a cloud of the dish alone; a depth image (--intrinsics) is a scan of "
                          "the scene: leave out --segmented")
    if args.cloud is not None and args.place:
        raise SpongeError("--place moves a --dish; a --cloud is planned where it was scanned")
    settings = PlanSettings(planner=args.planner, target=_target(args.target), centres=args.centres,
                            yaws_deg=_yaws(args.yaws), seed=_seed(args.seed),
                            time_limit=_not_negative(args.time_limit, "--time-limit", "seconds"),
                            confidence=args.confidence, strokes=args.strokes, stroke_spacing=args.stroke_spacing,
                            stroke_trust=args.stroke_trust, out_of_reach=args.out_of_reach,
                            cover_search=args.cover_search)
    press = PressSpec(force=_positive(args.force, "--force", "newtons"))
    start = _floats(args.start, 3, "--start") if args.start else None
    model = resolve_model(args.model)
    sponge = model.sponge  # the one the model was trained for
    out = _out_folder(args.out, "--out", "plan.json, plan.png and plan.html")
    camera = _floats(args.camera_pos, 3, "--camera-pos") if args.camera_pos else None
    n_points = _points(args.points)
    if args.cloud is not None and args.segmented:
        from sponge.perception.cloud_io import read_cloud_view

        view, source = read_cloud_view(args.cloud, args.up_axis, camera)
        name = Path(args.cloud).stem
    elif args.cloud is not None:
        from sponge.perception.depth_image import parse_intrinsics
        from sponge.perception.scan import read_scan_view

        crop = _floats(args.crop, 6, "--crop") if args.crop else None
        intrinsics = parse_intrinsics(args.intrinsics) if args.intrinsics else None
        view, source = read_scan_view(args.cloud, camera or (0.0, 0.0, 0.0), crop, intrinsics, args.depth_scale)
        name = Path(args.cloud).stem
    else:
        from sponge.geometry.mesh_io import resolve_dish

        dish = resolve_dish(args.dish, args.up_axis)
        if args.place:
            yaw, *shift = _floats(args.place, 4, "--place")
            dish = place_dish(dish, yaw, shift)
        view, source = sees_enough(look(dish), n_points), dish.source
        name = dish.name
    cloud = _cloud_for(model, view, n_points)
    robot = _press_filter(args, cloud, sponge, None if args.dish is None else dish, "scan_to_dish" in source)
    try:
        plan = plan_coverage(cloud, model, settings, start, sponge, press, admissible=robot)
    except SpongeError as exc:
        _refuse_if_no_press_is_possible(robot)
        if robot is None:
            raise
        raise SpongeError(f"{exc} (with --robot: of the {robot.kept} of {robot.kept + robot.dropped} candidate presses "
                          f"the {robot.arm.name} can make)") from None
    _refuse_if_no_press_is_possible(robot)
    if robot is not None:
        clear = "clear of the dish and the table" if robot.checker is not None else "(collisions not checked)"
        print(f"sponge: note: {robot.kept} of {robot.kept + robot.dropped} candidate presses are ones the "
              f"{robot.arm.name} can make {clear}; the plan uses only those", file=sys.stderr)
    if source.get("normals") == "estimated":  # a cloud file without normals (after its errors, if any)
        _warn_if_too_sparse_for_normals(view)
    record = plan_record(plan, cloud, dish={"name": name, "source": source}, model=_model_record(args.model, model),
                         sponge=dataclasses.asdict(sponge), press=press.to_dict(), start=start,
                         command=["sponge", *sys.argv[1:]])
    if robot is not None:
        record["robot"] = robot.record()
    return _write_plan(out, record, plan, cloud, model.name, sponge.size, start, args.json)


def _refuse_if_no_press_is_possible(robot) -> None:
    if robot is not None and robot.kept == 0:
        clear = " clear of the dish and the table" if robot.checker is not None else ""
        raise SpongeError(f"the {robot.arm.name} can make none of the {robot.dropped} candidate presses with the object "
                          f"at --object-pose{clear}; move the object (--object-pose) or hold the sponge further out "
                          "(--tool-offset)")


def _press_filter(args, cloud, sponge, dish, scan: bool):
    """``--robot``'s ``PressFilter`` for ``sponge plan`` (None without ``--robot``)."""
    from sponge.robot.collision import dish_obstacles
    from sponge.robot.export import PressFilter

    arm_options = ("tip_frame", "start_joints", "object_pose", "tool_offset")
    if args.robot is None:
        given = [f"--{name.replace('_', '-')}" for name in arm_options if getattr(args, name) is not None]
        if given or args.no_collision_check:
            raise SpongeError(f"{(given or ['--no-collision-check'])[0]} is for planning with an arm: give --robot too")
        return None
    if args.object_pose is None:
        raise SpongeError("--robot needs --object-pose: where the dish's frame lies in the robot's base frame")
    mesh = None if dish is None else dish.mesh
    arm, pose, checker = _arm_and_checker(args, sponge.size, lambda: dish_obstacles(cloud.points, cloud.camera_position,
                                                                                    mesh, scan))
    return PressFilter(arm, pose, cloud.points, cloud.normals, checker)


def _cloud_for(model, view, n_points: int):
    """``view`` thinned to a cloud as dense as ``model``'s training clouds; notes on stderr.

    A dish on which ``n_points`` would lie farther apart or closer together than in the model's
    training clouds gets more or fewer points (``perception.density``); a view that cannot give
    enough is planned as it is, with a warning.
    """
    from sponge.perception.density import at_density, spacing

    cloud = at_density(view.cloud, n_points, model.spacing_range)
    if model.spacing_range is None:
        return cloud
    low, high = model.spacing_range
    if len(cloud) != min(n_points, len(view)):
        print(f"sponge: note: planning on {len(cloud)} points, {spacing(cloud) * 1000:.1f} mm apart: the model was "
              f"trained on clouds {low * 1000:.1f}-{high * 1000:.1f} mm apart, and {n_points} points would not be",
              file=sys.stderr)
    if spacing(cloud) > 1.05 * high:
        print(f"sponge: warning: the cloud's points lie {spacing(cloud) * 1000:.1f} mm apart, sparser than the "
              f"model's training clouds (at most {high * 1000:.1f} mm): its contact maps are less reliable; "
              "give a denser cloud", file=sys.stderr)
    return cloud


def _warn_if_too_sparse_for_normals(view) -> None:
    from sponge.perception.cloud_io import NORMAL_MIN_NEIGHBOURS, NORMAL_RADIUS, too_few_neighbours

    sparse = float(too_few_neighbours(view.points).mean())
    if sparse > 0.5:
        print(f"sponge: warning: the cloud has no normals, and {sparse:.0%} of its points have fewer than "
              f"{NORMAL_MIN_NEIGHBOURS} others within {NORMAL_RADIUS * 1000:g} mm: its normals are fitted over a "
              "wider patch than the model's training normals, and the plan may miss more than it predicts; give "
              "normals (N x 6 columns) or a denser cloud", file=sys.stderr)


def _write_plan(out: Path, record: dict, plan, cloud, model_name: str, sponge_size, start, as_json: bool,
                clean=None) -> int:
    """``plan.json``, ``plan.png`` and ``plan.html`` into ``out``, and the summary printed."""
    from sponge.plan.plan_file import write_json
    from sponge.viz.plan_html import save_plan_html
    from sponge.viz.plan_png import save_plan_png

    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "plan.json", record)
    summary, name = record["summary"], record["dish"]["name"]
    title = (f"{name}: {summary['waypoints']} presses ({summary['planner']}, {model_name} model), predicted coverage "
             f"{summary['predicted_coverage']:.1%}, path {summary['path_length_m']:.2f} m")
    counts = plan.counts if clean is None else plan.counts + clean  # clean points drawn as covered once
    save_plan_png(out / "plan.png", cloud, plan.indices, plan.yaws, counts, sponge_size, title, start)
    save_plan_html(out / "plan.html", cloud, plan.indices, plan.yaws, counts, sponge_size, title, start)
    if as_json:
        print(json.dumps({k: v for k, v in summary.items() if k != "timings"} | {"out": str(out)}))
        return 0
    bound = "" if summary["lower_bound"] is None else f" (lower bound {summary['lower_bound']})"
    print(f"{name}: {summary['waypoints']} presses{bound}, predicted coverage {summary['predicted_coverage']:.2%}, "
          f"path {summary['path_length_m']:.3f} m, {summary['candidates']} candidates scored, "
          f"{summary['unreachable_points']} points no candidate reaches, {summary['plan_time_s']:.2f} s")
    print(f"wrote {out / 'plan.json'}, {out / 'plan.png'}, {out / 'plan.html'}")
    return 0


def _clean_points(path: str, n_points: int):
    """A mask of the clean points from FILE: a .npy bool mask or cloud indices, or a text file of indices."""
    import numpy as np

    file = Path(path)
    if not file.is_file():
        raise SpongeError(f"--clean file {path!r} does not exist")
    try:
        values = np.load(file, allow_pickle=False) if file.suffix == ".npy" else \
            np.loadtxt(file, delimiter=None if file.suffix != ".csv" else ",", ndmin=1)
    except (ValueError, UnicodeDecodeError, OSError) as exc:
        raise SpongeError(f"--clean file {path!r} is not a bool mask or a list of cloud indices: {exc}") from None
    values = np.asarray(values).ravel()
    if values.dtype == bool:
        if len(values) != n_points:
            raise SpongeError(f"--clean mask has {len(values)} entries; the plan's cloud has {n_points} points")
        return values
    if values.size and (not np.all(values == np.round(values)) or values.min() < 0 or values.max() >= n_points):
        raise SpongeError(f"--clean indices must be whole numbers in 0..{n_points - 1} (the plan's cloud points)")
    mask = np.zeros(n_points, dtype=bool)
    mask[values.astype(int)] = True
    return mask


def cmd_replan(args) -> int:
    from sponge.check.passes import later_pass_settings
    from sponge.plan.plan_file import cloud_from_record, plan_record, read_plan, settings_from_record
    from sponge.plan.planner import plan_coverage
    from sponge.robot.export import PressFilter
    from sponge.sim.press import PressSpec
    from sponge.sim.sponge_body import SpongeSpec

    if (args.clean is None) == (args.after is None):
        raise SpongeError("give exactly one of --clean FILE (the points seen clean) and --after PHOTO")
    if args.after is None and args.photo_intrinsics:
        raise SpongeError("--photo-intrinsics is for an --after photo")
    record = read_plan(args.plan)
    out = _out_folder(args.out, "--out", "plan.json, plan.png and plan.html")
    if out.resolve() == Path(args.plan).resolve().parent:
        raise SpongeError("--out is the folder of the plan being replanned; give another so that it is kept")
    cloud = cloud_from_record(record)
    photo = None
    if args.after is not None:
        from sponge.check.image_coverage import clean_from_photo
        from sponge.perception.depth_image import parse_intrinsics

        intrinsics = parse_intrinsics(args.photo_intrinsics, "--photo-intrinsics") if args.photo_intrinsics else None
        clean, photo = clean_from_photo(record, args.after, _marker_colour(args), intrinsics)
    else:
        clean = _clean_points(args.clean, len(cloud))
    sponge, press = SpongeSpec.from_dict(record["sponge"]), PressSpec(**record["press"])
    model = resolve_model(record["model"]["path"], sponge)
    waypoints = record["waypoints"]
    start = waypoints[-1]["position"] if waypoints else record.get("start")
    robot = PressFilter.from_record(record)  # a plan for an arm is replanned for it
    plan = plan_coverage(cloud, model, later_pass_settings(settings_from_record(record)), start, sponge, press,
                         clean=clean, admissible=robot)
    again = plan_record(plan, cloud, dish=record["dish"], model=record["model"], sponge=record["sponge"],
                        press=record["press"], start=start, command=["sponge", *sys.argv[1:]])
    if robot is not None:
        again["robot"] = robot.record()
    again["replanned_from"] = {"plan": str(args.plan), "clean_points": int(clean.sum())}
    if photo is not None:
        again["replanned_from"].update(photo=str(Path(args.after).resolve()), photo_points=photo)
    return _write_plan(out, again, plan, cloud, model.name, sponge.size, start, args.json, clean)


def cmd_execute(args) -> int:
    from sponge.check.execute import execute_record
    from sponge.plan.plan_file import cloud_from_record, read_plan

    _out_file(args.png, "--png")
    record = read_plan(args.plan)
    slide = args.slide or bool(record["settings"].get("strokes"))  # a stroke plan counts on its slides
    if args.passes > 1 or args.repair:
        from sponge.check.passes import wipe_record
        from sponge.sim.sponge_body import SpongeSpec

        model = resolve_model(record["model"]["path"], SpongeSpec.from_dict(record["sponge"]))
        wiped = wipe_record(record, model, args.passes, slide=slide, retries=args.retries, repair=args.repair,
                            reseat=args.reseat)
        result, summary = wiped.execution, wiped.summary()
    else:
        result = execute_record(record, slide=slide, retries=args.retries, reseat=args.reseat)
        summary = result.summary()
    summary["predicted_coverage"] = record["summary"]["predicted_coverage"]
    if args.png:
        from sponge.sim.sponge_body import SpongeSpec
        from sponge.viz.plan_png import save_plan_png

        cloud = cloud_from_record(record)
        title = (f"{record['dish']['name']}: executed {summary['waypoints']} presses, measured coverage "
                 f"{summary['coverage']:.1%} (predicted {summary['predicted_coverage']:.1%}), "
                 f"{summary['failed_presses']} failed" +
                 (f", {summary['retried_presses']} pressed again" if summary["retried_presses"] else "") +
                 (f", in {summary['passes']} passes" if summary.get("passes", 1) > 1 else "") +
                 (f", {summary['repair_presses']} added" if summary["repair_presses"] else ""))
        # The footprints as pressed: a retried press at the yaw that counted.
        save_plan_png(args.png, cloud, result.indices, result.yaws, (result.contact | result.swept).sum(axis=0),
                      SpongeSpec.from_dict(record["sponge"]).size, title, record.get("start"), counted="measured",
                      added=result.repaired)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"{record['dish']['name']}: measured coverage {summary['coverage']:.2%} (predicted "
          f"{summary['predicted_coverage']:.2%}) with {summary['waypoints']} presses, {summary['failed_presses']} "
          f"failed ({summary['retried_presses']} tried again), path {summary['path_length_m']:.3f} m, "
          f"{summary['wall_time_s']:.1f} s" +
          (f", {summary['repair_presses']} of the presses added on the way" if summary["repair_presses"] else ""))
    if summary.get("passes", 1) > 1:
        print(f"  {summary['passes']} pass(es) of {', '.join(map(str, summary['waypoints_per_pass']))} presses, "
              f"coverage after each {', '.join(f'{c:.2%}' for c in summary['coverage_after_pass'])}; planned "
              f"path {summary['planned_path_length_m']:.3f} m")
    for w in summary["per_waypoint"]:
        state = "ok" if w["converged"] else f"FAILED: {w['failure']}"
        if w["moved"]:
            state += f" after {w['retries']} more (moved down the wall to point {w['cloud_index']})"
        elif w["retries"]:
            state += f" after {w['retries']} more (turned to {w['yaw_deg']:.0f} deg)"
        swept = f", {w['swept_points']:4d} swept on the way" if slide else ""
        where = (f" (pass {w['pass'] + 1})" if summary.get("passes", 1) > 1 else "") + (" (repair)" if w["repair"] else "")
        print(f"  {w['order'] + 1:3d}{where}: {w['contact_points']:4d} points pressed{swept}, {w['new_points']:4d} new  {state}"
              + (f" ({w['slide_failure']})" if w["slide_failure"] else ""))
    return 0


SPONGE_SIZE_HELP = ("L,W,H: a sponge of this length, width and thickness in metres (default 0.112,0.078,0.018), "
                    "meshed and held like the default one")

RESEAT_HELP = ("slide between waypoints, and at each one lift and press afresh (a slid-in sponge is sheared and "
               "touches less than the press the model predicted)")
STROKE_TRUST_HELP = ("with --strokes: the share of the model's probability a slide's wipe counts with (default 0.75; "
                     "higher trusts the slides more, for fewer presses)")

COVER_SEARCH_HELP = ("with --planner ilp: steps of a search for a smaller cover after the LP's rounding (default 0: "
                     "none; 100 took 0-5 presses off each of eight dishes' plans, for 0.1-0.5 s more, and cost "
                     "coverage where the model is weakest)")

QUICK_BENCHMARK = dict(dishes=("plate",), placements=1, planners=("paper", "ilp"), models=("local", "rigid"),
                       target=0.6, centres=32, points=1024, n_sets=4)


def cmd_benchmark(args) -> int:
    from sponge.check.benchmark import BenchmarkSpec, run_benchmark, save_outputs

    def names(text):
        return tuple(s.strip() for s in text.split(",") if s.strip())

    _seed(args.seed)
    _out_folder(args.out, "--out", "results.json, table.md and the plot")
    if args.quick:
        spec = BenchmarkSpec(**QUICK_BENCHMARK, seed=args.seed)
    else:
        spec = BenchmarkSpec(dishes=names(args.dishes), up_axis=args.up_axis, placements=args.placements,
                             planners=names(args.planners), models=names(args.models), target=_target(args.target),
                             centres=args.centres, seed=args.seed, paper_model=args.paper_model,
                             local_model=args.local_model, confidence=args.confidence, slide=args.slide, strokes=args.strokes,
                             stroke_trust=args.stroke_trust, cover_search=args.cover_search,
                             out_of_reach=args.out_of_reach, retries=args.retries,
                             passes=args.passes, repair=args.repair, reseat=args.reseat, yaws_deg=_yaws(args.yaws))
    rows = run_benchmark(spec, args.out, log=(lambda text: None) if args.json else print, workers=args.workers)
    outputs = save_outputs(rows, args.out)
    if args.json:
        print(json.dumps({"rows": rows, "table": outputs["table"], "out": args.out}))
        return 0
    print((Path(args.out) / "table.md").read_text())
    print(f"wrote {args.out}/results.json, table.md, summary.json, coverage_vs_waypoints.png")
    return 0


def _marker_colour(args):
    """The marker's HSV box from ``--hue``, ``--min-saturation`` and ``--min-value`` (``_marker_arguments``)."""
    from sponge.check.image_coverage import MarkerColour

    hue = _floats(args.hue, 2, "--hue")
    return MarkerColour(hue_deg=(hue[0], hue[1]), min_saturation=args.min_saturation, min_value=args.min_value)


def _marker_arguments(parser, what: str = "") -> None:
    parser.add_argument("--hue", default="190,260", help=f"marker hue range in degrees{what} (default 190,260: blue)")
    parser.add_argument("--min-saturation", type=float, default=0.35, help="default 0.35")
    parser.add_argument("--min-value", type=float, default=0.15, help="default 0.15")


def cmd_image_coverage(args) -> int:
    from sponge.check.image_coverage import image_coverage

    result = image_coverage(args.before, args.after, args.mask, _marker_colour(args))
    if args.json:
        print(json.dumps(result))
    else:
        print(f"coverage {result['coverage_percent']:.2f}% ({result['n_before']} marker pixels before, "
              f"{result['n_after']} after, on {result['object_pixels']} object pixels)")
    return 0


def cmd_export(args) -> int:
    import numpy as np

    from sponge.plan.plan_file import read_plan
    from sponge.robot.collision import plan_obstacles
    from sponge.robot.export import export_plan, write_trajectory

    _out_folder(args.out, "--out", "trajectory.json and joints.csv")
    record = read_plan(args.plan)
    arm, pose, checker = _arm_and_checker(args, record["sponge"]["size"], lambda: plan_obstacles(record))
    spec = arm.spec
    made_for = record.get("robot")
    if made_for and (made_for["robot"] != arm.name or abs(made_for["tool_offset_m"] - arm.tool_offset) > 1e-9
                     or not np.allclose(made_for["object_pose"], pose, atol=1e-6)):
        print(f"sponge: note: the plan was made for the {made_for['robot']} with a {made_for['tool_offset_m']:g} m tool "
              f"offset and its own --object-pose; exported for the {arm.name} with a {arm.tool_offset:g} m one here, "
              "some of its presses may be out of reach or collide", file=sys.stderr)
    trajectory = export_plan(record, pose, arm, checker)
    summary = trajectory["summary"]
    if summary["waypoints"] and not summary["reachable"]:
        near, far = spec.reach
        where = (f"within about {near:g}-{far:g} m of the robot's base" if math.isfinite(far)
                 else "within the arm's reach")
        raise SpongeError(f"none of the {summary['waypoints']} waypoints is reachable by the {spec.name} with the "
                          f"object at --object-pose; place the object {where}")
    write_trajectory(args.out, trajectory)
    if summary.get("collision_checked") is False:
        print(f"sponge: warning: the {spec.name} URDF has no collision geometry: the export could not check the arm "
              "against the dish and the table", file=sys.stderr)
    if summary.get("colliding"):
        print(f"sponge: warning: {summary['colliding']} of {summary['waypoints']} waypoints would bring the arm within "
              f"{args.clearance * 1000:g} mm of the dish or the table ({', '.join(summary['colliding_links'])}) and "
              f"are left out of joints.csv: hold the sponge further out (--tool-offset, now {arm.tool_offset:g} m; "
              f"0.1 is a 10 cm holder) or move the object (--object-pose)", file=sys.stderr)
    if summary.get("colliding_moves"):
        print(f"sponge: warning: the joint-space moves to waypoints {summary['colliding_moves']} from the one before them "
              "pass within the clearance of the dish or the table: plan those moves with a motion planner",
              file=sys.stderr)
    if args.json:
        print(json.dumps(summary | {"out": args.out}))
        return 0
    print(f"{summary['reachable']} of {summary['waypoints']} waypoints reachable ({summary['yaw_flipped']} with the "
          f"sponge turned half a turn), unreachable: {summary['unreachable_orders'] or 'none'}; largest joint turn "
          f"{summary['max_joint_step_within_rad']:.2f} rad within a waypoint, "
          f"{summary['max_joint_step_between_rad']:.2f} rad between waypoints")
    if summary.get("collision_checked"):
        clearance = summary["min_clearance_m"]
        print(f"{summary['reachable'] - summary['colliding']} of them clear of the dish and the table"
              + ("" if clearance is None else f" (nearest {clearance * 1000:.1f} mm)"))
    print(f"wrote {args.out}/trajectory.json and {args.out}/joints.csv")
    return 0


def _arm_arguments(parser, robot: str | None, what_clearance_does: str) -> None:
    """The arm, where the object stands in its base frame, how the sponge is held, and the collision check."""
    parser.add_argument("--robot", default=robot, help="panda, ur3, ur5, ur10, xarm7 (example-robot-data's URDFs) or a "
                        ".urdf file (with --tip-frame)" + ("" if robot else "; plans only presses this arm can make"))
    parser.add_argument("--tip-frame", help="the URDF frame that holds the sponge, z toward the dish (named arms: "
                        "panda_hand_tcp, tool0, link_eef)")
    parser.add_argument("--start-joints", help="joint angles the arm starts from and the IK tries first, comma "
                        "separated (rad; default: the arm's usual start pose, or the middle of its joint ranges)")
    parser.add_argument("--object-pose", required=robot is not None,
                        help="the plan's frame in the robot's base frame: x,y,z,qx,qy,qz,qw, or a file with a 4x4 "
                             "matrix" + ("" if robot else " (with --robot)"))
    parser.add_argument("--tool-offset", type=float,
                        help="the tool frame to the sponge's pressing face along its z (m, default: the sponge's "
                             "thickness, 0.018 for the default sponge)")
    parser.add_argument("--clearance", type=float, default=0.005,
                        help=f"how near the arm may come to the dish and the table (m, default 0.005); {what_clearance_does}")
    parser.add_argument("--no-collision-check", action="store_true",
                        help="do not check the arm against the dish and the table (for a motion planner of your own)")


def _arm_and_checker(args, sponge_size, obstacles):
    """The arm of ``--robot`` holding the sponge, the object's pose and a collision checker (None with
    ``--no-collision-check``); ``obstacles``: () -> ``Obstacles``."""
    from sponge.robot.arm import Arm, arm_spec
    from sponge.robot.collision import CollisionChecker
    from sponge.robot.export import parse_pose

    start = None if args.start_joints is None else _floats(args.start_joints, None, "--start-joints")
    spec = arm_spec(args.robot, args.tip_frame, start)
    if not _finite(args.clearance, "--clearance") >= 0:
        raise SpongeError(f"--clearance must be zero or more (m), got {args.clearance}")
    pose = parse_pose(args.object_pose)
    # The hand holds the sponge by its top: the pressing face is one sponge thickness beyond it.
    offset = sponge_size[2] if args.tool_offset is None else args.tool_offset
    arm = Arm(spec, tool_offset=_positive(offset, "--tool-offset", "m"))
    checker = None if args.no_collision_check else CollisionChecker(arm, obstacles(), pose, args.clearance, sponge_size)
    return arm, pose, checker


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="sponge", description="Deformation-aware coverage planning with a soft sponge.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("press", help="simulate one press of the sponge on a dish and label its contact map")
    p.add_argument("--dish", required=True, help="bowl, plate, pan, square, or a mesh file (OBJ/STL/PLY)")
    p.add_argument("--up-axis", default="z", choices=["x", "y", "z"], help="up axis of a mesh file (default z)")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--index", type=int, help="cloud index of the contact point")
    where.add_argument("--at", help="X,Y,Z: press at the cloud point nearest to this position (m)")
    p.add_argument("--yaw", type=float, required=True, help="yaw of the sponge about the normal (degrees)")
    p.add_argument("--force", type=float, default=5.0, help="target force in newtons (default 5)")
    p.add_argument("--young", type=float, help="Young's modulus of the sponge in Pa (default 3e4)")
    p.add_argument("--sponge-size", help=SPONGE_SIZE_HELP)
    p.add_argument("--points", type=int, default=2048, help="points in the cloud (default 2048)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--png", help="write a picture of the cloud and the contact map here")
    p.set_defaults(func=cmd_press)

    g = sub.add_parser("generate", help="simulate many presses into a contact dataset (HDF5), resumably")
    g.add_argument("--dishes", required=True, help="families with counts and/or mesh files, e.g. bowl:4,plate:3,a.obj")
    g.add_argument("--presses", type=int, required=True, help="converged presses wanted per dish")
    g.add_argument("--out", required=True, help="dataset file (.h5); an existing one is resumed")
    g.add_argument("--heldout", help="dishes kept out of training, same syntax as --dishes")
    g.add_argument("--heldout-presses", type=int, default=50, help="converged presses per held-out dish (50)")
    g.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    g.add_argument("--seed", type=int, default=0, help="master seed of every draw (default 0)")
    g.add_argument("--executor", choices=["local", "ray"], default="local", help="local processes or Ray tasks")
    g.add_argument("--ray-address", help="address of an existing Ray cluster (default: start a local one)")
    g.add_argument("--force", type=float, default=5.0, help="press force in newtons (default 5)")
    g.add_argument("--force-range", help="LOW,HIGH: draw the force uniformly instead, e.g. 1,15")
    g.add_argument("--young-range", help="LOW,HIGH: draw Young's modulus log-uniformly (Pa)")
    g.add_argument("--young", type=float, help="Young's modulus of the sponge in Pa (default 3e4)")
    g.add_argument("--sponge-size", help=SPONGE_SIZE_HELP)
    g.add_argument("--up-axis", default="z", choices=["x", "y", "z"], help="up axis of mesh files")
    g.add_argument("--points", type=int, default=2048, help="points per cloud (default 2048)")
    g.add_argument("--save-every", type=float, default=30.0, help="seconds between saves (default 30)")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(func=cmd_generate)

    t = sub.add_parser("train", help="train a contact model on a dataset (CPU)")
    t.add_argument("--data", required=True, help="contact dataset (.h5)")
    t.add_argument("--arch", default="local", help="local (our model) or paper (the paper's PointNet)")
    t.add_argument("--backbone", default="heightmap",
                   help="local model's network: heightmap (U-Net on the patch's height map) or pointnet")
    t.add_argument("--symmetry", default="average",
                   help="height map: average (U-Net on the patch and on it half turned) or canonical "
                        "(once, on the patch mirrored into a canonical image: half the work)")
    t.add_argument("--paper-net", default="qi",
                   help="paper model's network: qi (Qi et al.'s PointNet segmentation network, as the "
                        "paper) or compact (a smaller PointNet, the paper model before 2026-12-25)")
    t.add_argument("--out", required=True, help="folder for model.pt and card.json; a training run stopped "
                                            "there (its checkpoint.pt) is resumed when started again")
    t.add_argument("--epochs", type=int, default=60)
    t.add_argument("--batch", type=int, default=32)
    t.add_argument("--lr", type=float, help="Adam's learning rate (default 2e-3; 1e-3 for --arch paper "
                                            "with the qi net, as Qi et al.)")
    t.add_argument("--patience", type=int, default=10, help="early stopping patience in epochs")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--max-minutes", type=float, help="stop training after this long")
    t.add_argument("--init", help="start from this trained model folder (same --arch) and train further")
    t.add_argument("--teacher", nargs="+", metavar="DIR",
                   help="distil these trained model folders: targets mix each label with their mean probability "
                        "over the patch and its mirror image (height-map models of the same grid)")
    t.add_argument("--teacher-weight", type=float, default=0.5,
                   help="share of the teachers' probability in each target, 0 to 1 (default 0.5)")
    t.add_argument("--drop-points", type=float, default=0.0,
                   help="height map: drop a random share of each training patch's points, up to this (0 to 0.9), "
                        "to learn clouds sparser than the dataset's")
    t.set_defaults(func=cmd_train)

    e = sub.add_parser("evaluate-model", help="precision, recall, F1, IoU of a contact model on a dataset")
    e.add_argument("--data", required=True)
    e.add_argument("--model", default="default", help="default (bundled), rigid, or a model folder")
    e.add_argument("--json", action="store_true")
    e.add_argument("--no-posed", action="store_true", help="skip the rotated and shifted copies")
    e.set_defaults(func=cmd_evaluate_model)

    pl = sub.add_parser("plan", help="plan presses that cover a dish, and their order")
    pl.add_argument("--dish", help="bowl, plate, pan, square, or a mesh file (OBJ/STL/PLY)")
    pl.add_argument("--cloud", help="a depth scan of the dish on its table instead (.npy/.xyz/.ply/.pcd, metres, "
                    "or a 16-bit depth image .png with --intrinsics)")
    pl.add_argument("--intrinsics", help="fx,fy,cx,cy (pixels) of a depth image --cloud, or a JSON file (Open3D's "
                    "intrinsic_matrix, or fx, fy, cx/ppx, cy/ppy)")
    pl.add_argument("--depth-scale", type=float,
                    help="a depth image's units per metre (default 1000: millimetres)")
    pl.add_argument("--camera-pos", help="X,Y,Z: the sensor's position in the scan's frame (default 0,0,0: "
                    "the sensor's own frame)")
    pl.add_argument("--crop", help="XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX: keep only this box of the scan (m)")
    pl.add_argument("--segmented", action="store_true", help="the --cloud holds the dish alone, Z up: no "
                    "table to remove (the camera is then above it unless --camera-pos says otherwise)")
    pl.add_argument("--up-axis", default="z", choices=["x", "y", "z"], help="up axis of a mesh or cloud file")
    pl.add_argument("--place", help="YAW,X,Y,Z: turn the dish by YAW degrees about the vertical and shift it (m)")
    pl.add_argument("--model", default="default", help="default (bundled), rigid, or a model folder")
    pl.add_argument("--planner", default="ilp", help="ilp (default), greedy, or paper")
    pl.add_argument("--target", default="1.0", help="fraction of points to cover (default 1.0), or max")
    pl.add_argument("--out-of-reach", default="stop", choices=["stop", "max", "scale"],
                    help="where no candidate set reaches --target: an error naming the best reachable coverage "
                         "(stop, default), every reachable point (max), or the target's fraction of them (scale)")
    pl.add_argument("--centres", type=int, default=128, help="candidate press points (default 128)")
    pl.add_argument("--confidence", type=float, help="probability at which a point counts as covered "
                    "(default: the model's threshold; higher = more presses, fewer missed points)")
    pl.add_argument("--strokes", action="store_true", help="plan for sliding between presses (execute slides): "
                    "what the slides wipe counts, presses that then add nothing are dropped")
    pl.add_argument("--stroke-spacing", type=float, default=0.015, help="with --strokes: metres between the "
                    "presses a slide's wipe is predicted as (default 0.015; coarser plans faster, with more presses)")
    pl.add_argument("--stroke-trust", type=float, default=0.75, help=STROKE_TRUST_HELP)
    pl.add_argument("--yaws", default="-45,0,45,90", help="candidate yaws in degrees (default -45,0,45,90)")
    pl.add_argument("--start", help="X,Y,Z: the tool's start position (m), where the tour begins")
    pl.add_argument("--cover-search", type=int, default=0, help=COVER_SEARCH_HELP)
    pl.add_argument("--time-limit", type=float, default=0.0, help="seconds of branch and bound for --planner ilp "
                    "beside the LP rounding (default 0: none; in 0.3 s it never beat the rounding on the built-in "
                    "and YCB dishes)")
    pl.add_argument("--force", type=float, default=5.0, help="press force in newtons (default 5)")
    pl.add_argument("--points", type=int, default=2048,
                    help="points in the cloud (default 2048; more or fewer where that many would lie farther "
                         "apart or closer together than in the model's training clouds)")
    pl.add_argument("--seed", type=int, default=0)
    _arm_arguments(pl, None, "a press that cannot keep it is not planned")
    pl.add_argument("--out", required=True, help="folder for plan.json, plan.png and plan.html")
    pl.add_argument("--json", action="store_true", help="print a one-object JSON summary")
    pl.set_defaults(func=cmd_plan)

    rp = sub.add_parser("replan", help="plan again for what is still dirty after a plan was wiped")
    rp.add_argument("--plan", required=True, help="plan.json of the pass that was wiped")
    rp.add_argument("--clean", help="the plan's cloud points seen clean: a .npy bool mask or "
                    "index array, or a .txt/.csv of cloud indices")
    rp.add_argument("--after", help="instead of --clean: a photo after wiping, by the scan's sensor from where it "
                    "scanned (colour registered to depth); points where it shows the marker are dirty")
    rp.add_argument("--photo-intrinsics", help="fx,fy,cx,cy of the --after photo or a JSON file (default: the depth "
                    "image's the plan was made from)")
    _marker_arguments(rp, " for --after")
    rp.add_argument("--out", required=True, help="folder for the new plan.json, plan.png and plan.html")
    rp.add_argument("--json", action="store_true", help="print a one-object JSON summary")
    rp.set_defaults(func=cmd_replan)

    x = sub.add_parser("execute", help="execute a plan in the physics and measure the coverage it gets")
    x.add_argument("--plan", required=True, help="plan.json written by 'sponge plan'")
    x.add_argument("--slide", action="store_true", help="stay pressed and slide between waypoints")
    x.add_argument("--reseat", action="store_true", help=RESEAT_HELP)
    x.add_argument("--retries", type=int, default=0, choices=[0, 1, 2, 3],
                   help="press a failed waypoint again turned +45 degrees, then -45, then (3) a blocked one "
                        "moved 3-8 mm down the wall (default 0: no retry)")
    x.add_argument("--passes", type=int, default=1, choices=range(1, 6), metavar="1..5",
                   help="wipe again what the physics says a pass missed, planned with the plan's model and "
                        "settings, up to this many passes in all (default 1: the plan as it is)")
    x.add_argument("--repair", action="store_true",
                   help="after every press, press at once where the presses so far really missed and no later "
                        "press is meant to reach (with the plan's model)")
    x.add_argument("--json", action="store_true", help="print one JSON object")
    x.add_argument("--png", help="write a picture of the measured coverage here")
    x.set_defaults(func=cmd_execute)

    b = sub.add_parser("benchmark", help="the paper's protocol: random placements, plan, execute, coverage")
    b.add_argument("--dishes", default="bowl,plate,pan,square", help="built-in names and/or mesh files, comma-separated")
    b.add_argument("--up-axis", default="z", choices=["x", "y", "z"], help="up axis of mesh files")
    b.add_argument("--placements", type=int, default=20, help="random placements per dish (default 20)")
    b.add_argument("--planners", default="paper,greedy,ilp")
    b.add_argument("--models", default="local,rigid", help="from local, paper, rigid, oracle (default local,rigid)")
    b.add_argument("--paper-model", help="trained paper model folder, for --models paper")
    b.add_argument("--local-model", default="default", help="trained local model folder (default: the bundled one)")
    b.add_argument("--target", default="0.98", help="planning coverage target (default 0.98), or max")
    b.add_argument("--out-of-reach", default="max", choices=["max", "scale"],
                   help="where no candidate set reaches --target: plan every reachable point (max, default) "
                        "or the target's fraction of them (scale)")
    b.add_argument("--centres", type=int, default=128, help="candidate points per plan (default 128)")
    b.add_argument("--yaws", default="-45,0,45,90", help="candidate yaws in degrees (default -45,0,45,90)")
    b.add_argument("--confidence", type=float, help="probability at which a point counts as covered (learned models)")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--slide", action="store_true", help="execute with the sponge sliding between waypoints")
    b.add_argument("--reseat", action="store_true", help=RESEAT_HELP)
    b.add_argument("--strokes", action="store_true", help="plan greedy/ilp for sliding between presses (implies --slide)")
    b.add_argument("--stroke-trust", type=float, default=0.75, help=STROKE_TRUST_HELP)
    b.add_argument("--cover-search", type=int, default=0, help=COVER_SEARCH_HELP)
    b.add_argument("--retries", type=int, default=0, choices=[0, 1, 2, 3],
                   help="execution presses a failed waypoint again turned +45, then -45 degrees, then (3) a "
                        "blocked one moved 3-8 mm down the wall (default 0)")
    b.add_argument("--passes", type=int, default=1, choices=range(1, 6), metavar="1..5",
                   help="wipe again what a pass really missed, up to this many passes (default 1: open loop)")
    b.add_argument("--repair", action="store_true",
                   help="after every press, press at once where the presses so far really missed and no later "
                        "press is meant to reach")
    b.add_argument("--workers", type=int, default=1,
                   help="placements run side by side in this many processes, one thread each (default 1)")
    b.add_argument("--quick", action="store_true", help="a small version (one plate placement) for tests")
    b.add_argument("--out", required=True, help="folder for results.json, table.md and the plot (resumes)")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.set_defaults(func=cmd_benchmark)

    ic = sub.add_parser("image-coverage", help="the paper's real-robot metric from before/after photos")
    ic.add_argument("before", help="photo of the object with the marker, before wiping")
    ic.add_argument("after", help="photo after wiping, same camera and framing")
    ic.add_argument("--mask", help="white-on-black image of the object: only its pixels count")
    _marker_arguments(ic)
    ic.add_argument("--json", action="store_true")
    ic.set_defaults(func=cmd_image_coverage)

    ex = sub.add_parser("export", help="the plan as robot poses and joint angles (Franka Panda, UR, xArm or a URDF)")
    ex.add_argument("--plan", required=True, help="plan.json written by 'sponge plan'")
    _arm_arguments(ex, "panda", "a waypoint that cannot keep it is left out of joints.csv")
    ex.add_argument("--out", required=True, help="folder for trajectory.json and joints.csv")
    ex.add_argument("--json", action="store_true")
    ex.set_defaults(func=cmd_export)

    d = sub.add_parser("dataset", help="inspect a contact dataset")
    dsub = d.add_subparsers(dest="dataset_command", required=True, parser_class=_Parser)
    info = dsub.add_parser("info", help="counts per dish, failure rate, label balance and the spec")
    info.add_argument("file")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    info.add_argument("--png", help="write a picture of a few contact maps per dish here")
    info.set_defaults(func=cmd_dataset_info)
    return parser


def _command_parser(parser: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.ArgumentParser:
    """The (sub)parser of the command ``args`` was parsed for (``dataset info`` included)."""
    for action in parser._subparsers._group_actions:  # argparse keeps no public handle on them
        sub = action.choices.get(getattr(args, action.dest, None))
        if sub is not None:
            return _command_parser(sub, args) if sub._subparsers else sub
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:  # name the command whose options were wrong, not the top-level parser
            _command_parser(parser, args).error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2), already printed
        return int(exc.code or 0)
    try:
        return args.func(args)
    except SpongeError as exc:
        print(f"sponge: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sponge: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `sponge dataset info FILE | head`: the reader left, not an error
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # a file or folder the system refused (full disk, permissions): no traceback
        if exc.filename is None:
            raise
        print(f"sponge: error: {exc.strerror or exc}: {exc.filename!r}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
