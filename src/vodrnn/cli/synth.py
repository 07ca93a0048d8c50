"""``vodrnn synth``: render a synthetic KITTI sequence along a real or given trajectory."""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable
from typing import TYPE_CHECKING

from vodrnn.cli._args import non_negative_int, notice_printer, parse_frames
from vodrnn.errors import InputError
from vodrnn.frames import FrameRange

#: ``vodrnn.datasets.synthetic.stream.GROUND_TRUTHS`` (kept equal by a test): that module imports
#: numpy, which registering the command does not.
GROUND_TRUTHS = ("given", "rendered")

if TYPE_CHECKING:
    import numpy as np

#: Largest image side [px] the renderer is asked for (its scene image adds a margin on each side).
MAX_IMAGE_SIDE = 4096
#: A rendered camera this far [m] from the given poses' position is said so.
DEPARTURE_NOTICE_M = 0.1


def _numbers(text: str, count: int, option: str, example: str) -> list[float]:
    parts = text.replace("x", ",").split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != count or not all(math.isfinite(v) and v > 0 for v in values):
        raise InputError(f"{option} {text!r}: expected {example} (positive numbers)")
    return values


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "synth", help="render a synthetic KITTI sequence (procedural street along a trajectory)",
        description="Render a procedural street world along a trajectory and write it in KITTI "
                    "odometry layout (image_0/, calib.txt, times.txt, synth.json, poses/NN.txt).")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--kitti-trajectory", metavar="NN",
                     help="drive the shipped KITTI ground-truth trajectory NN (00-10)")
    src.add_argument("--poses", metavar="FILE",
                     help="drive the trajectory in a KITTI pose file (rendered along the path a car can "
                          "drive under it, as for KITTI's: steps sideways or steeply up are clipped, said "
                          "when they are; poses/NN.txt keeps the file's poses)")
    p.add_argument("--seq", required=True, metavar="NN",
                   help="sequence name to write (letters, digits, _ or -); KITTI 00-10 set the image size "
                        "and nominal calibration")
    p.add_argument("--out", required=True, metavar="ROOT",
                   help="dataset root to write into (a sequence there that synth did not write is refused)")
    p.add_argument("--frames", type=parse_frames, metavar="A:B",
                   help="render poses A..B-1 only (default: all), written as frames 0.. of their own: "
                        "images 000000.png.., times from 0, poses relative to pose A (synth.json keeps A)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="world and noise seed (default 0)")
    p.add_argument("--nuisance", default="default", metavar="default|none|FILE",
                   help="imaging nuisances: realistic 'default' (the default), clean 'none', or a TOML file of "
                        "parameters over the file's base = 'none' (if it sets no base) or 'default' (keys and "
                        "units: README)")
    p.add_argument("--size", metavar="WxH",
                   help="override the image size [px] (default: the KITTI sequence's); the intrinsics stay the "
                        "sequence's (a crop from the top left), so give --intrinsics too for a scaled camera")
    p.add_argument("--ground-truth", choices=GROUND_TRUTHS, default="given",
                   help="what poses/NN.txt holds: the poses as given ('given', the default: a GPS/IMU ground "
                   "truth keeps its glitches) or the path the camera was rendered along ('rendered': steps no "
                   "car can drive clipped, so the ground truth is the camera's own motion)")
    p.add_argument("--intrinsics", metavar="FX,FY,CX,CY",
                   help="override the nominal intrinsics [px] (default: the KITTI sequence's calib.txt; both "
                   "--size and --intrinsics are needed for a --seq that is not 00-10)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vodrnn.cli._progress import progress_bar
    from vodrnn.datasets.kitti import (KITTI_CAMERAS, Calibration, check_sequence_name, kitti_camera,
                                       principal_point_inside, read_poses)
    from vodrnn.datasets.synthetic import load_kitti_trajectory, load_nuisances, require_renderer, write_sequence

    check_sequence_name(args.seq, "--seq")
    nuisances = load_nuisances(args.nuisance)
    if args.kitti_trajectory:
        poses, source = load_kitti_trajectory(args.kitti_trajectory), f"KITTI ground truth {args.kitti_trajectory}"
    else:
        poses, source = read_poses(args.poses), f"pose file {args.poses}"
    frames = (args.frames or FrameRange()).resolve(len(poses), "--frames",
                                                   minimum=1)
    calibration, size = kitti_camera(args.seq) if args.seq in KITTI_CAMERAS else (None, None)
    if args.size:
        sides = re.fullmatch(r"([0-9]+)x([0-9]+)", args.size)  # digits only: not 1e2, 640.0 or 640,192
        if not sides:
            raise InputError(f"--size {args.size!r}: expected WxH in whole pixels, e.g. 640x192")
        size = (int(sides[1]), int(sides[2]))
    if args.intrinsics:
        fx, fy, cx, cy = _numbers(args.intrinsics, 4, "--intrinsics", "FX,FY,CX,CY")
        calibration = Calibration.from_intrinsics(fx, fy, cx, cy)
    if calibration is None or size is None:
        raise InputError(f"--seq {args.seq!r} is not a KITTI sequence 00-10: give both --size and --intrinsics")
    if not all(16 <= side <= MAX_IMAGE_SIDE for side in size):
        raise InputError(f"--size {size[0]}x{size[1]}: each side must be 16 to {MAX_IMAGE_SIDE} px")
    given = "--intrinsics" if args.intrinsics else f"KITTI {args.seq}'s calibration"
    for K, which in ((calibration.K, ""),
                     (nuisances.true_intrinsics(calibration.K), " with the nuisances' principal_offset_px")):
        if not principal_point_inside(K, *size):
            cx, cy = K[:2, 2]
            raise InputError(f"the principal point of {given} ({cx:g}, {cy:g}) px{which} is outside the "
                             f"{size[0]}x{size[1]} image" + ("" if args.intrinsics else
                                                             "; give --intrinsics for a camera of that size"))
    _say_departure(poses, frames, args.seq, args.ground_truth, notice_printer("synth"))
    require_renderer()
    with progress_bar(f"synth {args.seq}") as progress:
        out = write_sequence(args.out, args.seq, poses, calibration, size, nuisances, args.seed, frames,
                             source, progress, ground_truth=args.ground_truth)
    print(f"wrote {len(frames)} frame{'s' if len(frames) != 1 else ''} to {out}")
    return 0


def _say_departure(poses: "np.ndarray", frames: range, seq: str, ground_truth: str,
                   notice: Callable[[str], None]) -> None:
    """A notice when the rendered (drivable) camera path leaves the given poses (N, 4, 4) [m], and
    which of the two ``poses/SEQ.txt`` holds (``ground_truth``: "given" or "rendered")."""
    import numpy as np

    from vodrnn.datasets.synthetic.trajectories import drivable_poses

    gap = np.linalg.norm(drivable_poses(poses)[:, :3, 3] - poses[:, :3, 3], axis=1)[frames.start:frames.stop]
    worst = int(np.argmax(gap))
    if gap[worst] > DEPARTURE_NOTICE_M:
        held = (f"poses/{seq}.txt keeps the given poses, as a GPS/IMU ground truth would (--ground-truth "
                "rendered writes the camera's path)") if ground_truth == "given" else \
            f"poses/{seq}.txt holds the camera's path (--ground-truth rendered)"
        notice(f"the camera is rendered along the path a car can drive under the poses: up to "
               f"{gap[worst]:.2f} m from them at pose {frames.start + worst} (steps sideways or steeply up "
               f"are clipped); {held}")
