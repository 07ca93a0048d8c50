"""``vodrnn correct``: apply a trained corrector to every VO log of a run folder."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("correct", help="write corrected trajectories of a run folder or of any VO",
                              description="Write OUT/<corrector>_poses/NN.txt for every "
                              "OUT/logs/NN.npz, the same frames as OUT/vo_poses/NN.txt; or, with --est, "
                              "DIR/NN.txt (NN.tum) for every trajectory EST_DIR/NN.txt (NN.tum) of another "
                              "VO (its "
                              "translation steps kept, its rotation increments corrected).")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--runs", metavar="OUT", help="run folder holding logs/NN.npz")
    where.add_argument("--est", metavar="EST_DIR",
                       help="folder of another VO's trajectories NN.txt (KITTI) or NN.tum (TUM, with --times)")
    p.add_argument("--out", metavar="DIR",
                   help="with --est: folder for the corrected trajectories in their input's format (NN.tum at "
                   "the input's timestamps; NN.txt: 12 columns, or 13 with the frame index where the input "
                   "skips frames or does not start at frame 0) and vodrnn_correct.json; not EST_DIR")
    p.add_argument("--times", metavar="ROOT", help="with --est: KITTI root whose sequences/NN/times.txt date TUM "
                   "files (needed for NN.tum input)")
    p.add_argument("--model", required=True, help="model file written by 'vodrnn train'")
    p.add_argument("--gt", metavar="POSES_DIR",
                   help="start each trajectory at the ground-truth pose of its first frame (default: at the "
                   "start pose the VO log records, or the input trajectory's first pose)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from vodrnn.cli._progress import counted, progress_bar
    from vodrnn.drnn.correctors import load_corrector
    from vodrnn.errors import InputError
    from vodrnn.fileio import check_writable
    from vodrnn.run.correct import correct_logs, load_logs
    from vodrnn.run.layout import RunFolder
    from vodrnn.run.sources import PoseFolder

    if (args.est is None) != (args.out is None):
        raise InputError("--out goes with --est (a run folder's corrected poses go into the run folder)")
    if args.times is not None and args.est is None:
        raise InputError("--times goes with --est (it dates TUM trajectories)")
    if args.out is not None:
        check_writable(args.out, folder=True, label="--out")  # before any work
    corrector = load_corrector(args.model)
    if args.gt is not None and not Path(args.gt).is_dir():
        raise InputError(f"{args.gt}: ground-truth folder not found (--gt needs a folder of NN.txt)")
    gt = None if args.gt is None else PoseFolder(Path(args.gt))
    if args.est is not None:
        from vodrnn.trajectories import check_corrector, correct_folder

        check_corrector(corrector, str(args.model))
        written = correct_folder(args.est, corrector, args.out, args.gt, args.times)
        print(f"wrote {counted(len(written), 'corrected trajectory', 'corrected trajectories')} to {Path(args.out)}")
        return 0
    folder = RunFolder(args.runs)
    folder.check_writable()  # NAME_poses/ goes there
    with folder.lock():  # first: a run still writing its logs is said so, not "run vodrnn vo first"
        logs = load_logs(folder)
        has_moments = all(log.header.get("moments", True) for log in logs.values())
        with progress_bar(f"correct {corrector.name}", unit="sequence") as progress:
            written = correct_logs(folder, logs, corrector, gt, has_moments, progress=progress)
    print(f"wrote {counted(len(written), 'trajectory', 'trajectories')} to {written[0].parent}")
    return 0
