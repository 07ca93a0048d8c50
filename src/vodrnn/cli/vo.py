"""``vodrnn vo``: run the monocular VO on KITTI-layout sequences and write VO logs and trajectories."""

from __future__ import annotations

import argparse

from vodrnn.cli._args import add_parallel, notice_printer, parse_frames
from vodrnn.vo.config import DETECTORS


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``vo`` sub-command."""
    p = subparsers.add_parser(
        "vo", help="run the monocular VO on sequences",
        description="Run the monocular VO and write OUT/logs/NN.npz and OUT/vo_poses/NN.txt "
                    "(ground-truth scale unless --scale says otherwise, first pose = ground-truth pose "
                    "of the first frame or the identity). "
                    "Logs made from the same images, frames and configuration are reused.")
    p.add_argument("--dataset", required=True, metavar="ROOT", help="KITTI odometry root")
    p.add_argument("--seq", required=True, nargs="+", metavar="NN", help="sequence names")
    p.add_argument("--frames", type=parse_frames, metavar="A:B", help="frames A to B-1 (default: all)")
    p.add_argument("--detector", choices=DETECTORS,
                   help="feature back end: its preset configuration, or with --config only the detector (default: klt, "
                   "or the --config file's)")
    p.add_argument("--config", metavar="FILE", help="VO options in TOML (flat or under [vo])")
    p.add_argument("--scale", metavar="SOURCE",
                   help="step lengths: 'gt' (ground truth, the default) or 'camera-height[=H]' "
                        "(from the road and the camera height H in metres, default 1.65; no ground truth needed)")
    add_parallel(p)
    p.add_argument("--out", required=True, metavar="OUT", help="output folder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the VO on every requested sequence; returns the exit code."""
    from vodrnn.cli._progress import progress_bar
    from vodrnn.datasets.kitti import check_sequence_name
    from vodrnn.errors import InputError
    from vodrnn.run.layout import RunFolder
    from vodrnn.run.sources import KittiSource
    from vodrnn.frames import FrameRange
    from vodrnn.run.vo import run_vo
    from vodrnn.vo.config import VOConfig, detector_preset

    for seq in args.seq:  # here for the option's name (the source checks them too)
        check_sequence_name(seq, "--seq")
    twice = sorted({seq for seq in args.seq if args.seq.count(seq) > 1})
    if twice:
        raise InputError(f"--seq {' '.join(args.seq)}: {', '.join(twice)} given twice")
    if args.config:
        config = VOConfig.from_toml(args.config)
        config = config.replace(detector=args.detector) if args.detector else config
    else:
        config = detector_preset(args.detector or "klt")
    if args.scale:
        try:
            config = config.replace(scale=args.scale)  # a height in it replaces the --config file's
        except ValueError as exc:
            raise InputError(f"--scale: {exc}") from None
    source = KittiSource(args.dataset, args.seq, need_poses=config.scale == "gt")  # camera-height needs none
    folder = RunFolder(args.out)
    folder.check_writable(args.seq)
    # one bar over every sequence: its total known from the start, not growing as sequences start
    lengths = {seq: len((args.frames or FrameRange()).resolve(source.n_frames(seq),
                                                                f"{source.description}, sequence {seq}"))
               for seq in args.seq}
    frames_done: dict[str, int] = {}
    with progress_bar("vo") as bar:
        def report(seq: str, done: int, total: int) -> None:
            frames_done[seq] = done
            bar(sum(frames_done.values()), sum(lengths.values()))

        run_vo(source, {seq: args.frames for seq in args.seq}, config, folder, args.workers, report,
               notice_printer("vo"), args.cluster)
        if frames_done:  # the sequences whose logs were reused are done too
            bar(sum(lengths.values()), sum(lengths.values()))
    for seq in args.seq:
        print(f"{seq}: {folder.log(seq)}  {folder.vo_poses(seq)}")
    return 0
