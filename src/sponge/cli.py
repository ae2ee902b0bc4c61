"""The ``sponge`` command. Thin: it parses arguments, calls the library and prints."""

from __future__ import annotations

import argparse
import json
import math
import sys

from sponge.exceptions import SpongeError


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2, no usage dump
        self.exit(2, f"sponge: error: {message} (see 'sponge {self.prog.split()[-1]} --help')\n")


def _floats(text: str, count: int, what: str) -> list[float]:
    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise SpongeError(f"{what} must be {count} finite comma-separated numbers, got {text!r}")
    return values


def _finite(value: float, what: str) -> float:
    if not math.isfinite(value):
        raise SpongeError(f"{what} must be a finite number, got {value}")
    return value


def cmd_press(args) -> int:
    import numpy as np

    from sponge.geometry.mesh_io import resolve_dish
    from sponge.perception.camera import capture
    from sponge.sim.press import PressSpec, press
    from sponge.sim.scene import PressScene
    from sponge.sim.sponge_body import SpongeSpec

    yaw = _finite(args.yaw, "--yaw")
    force = _finite(args.force, "--force")
    if force <= 0:
        raise SpongeError(f"--force must be positive (newtons), got {force}")
    sponge = SpongeSpec() if args.young is None else SpongeSpec(young=_finite(args.young, "--young"))
    dish = resolve_dish(args.dish, args.up_axis)
    cloud = capture(dish, n_points=args.points)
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
    p.add_argument("--points", type=int, default=2048, help="points in the cloud (default 2048)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--png", help="write a picture of the cloud and the contact map here")
    p.set_defaults(func=cmd_press)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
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


if __name__ == "__main__":
    sys.exit(main())
