"""The ``outcome`` command line.

``outcome run STAGE --task TASK [--set KEY=VALUE ...] [--workers N] [--scheduler ADDRESS | --cluster slurm] [--root DIR]``
runs one stage (``dvc.yaml``'s commands are this same command); ``outcome show PATH``
prints an artefact's schema, provenance and row counts; ``outcome verify PATH|--all`` reads
every byte of the artefacts and checks manifests, checksums and provenance; ``outcome list`` the registered
stages and tasks; ``outcome scores`` the trained models' scores, family by family of the
robustness suite; ``outcome modes|label|report TASK`` serve the labellers. User errors print one readable message and exit with status 2.

A user error is a :class:`~pipeline.errors.FactoryError`, or an ``OSError`` of the machine
rather than of the code (no permission, a read-only file system, a full disk or quota):
one line ``error: FILE: REASON (what to do)``. ``--debug`` (or ``OUTCOME_DEBUG=1``) lets
both through with their traceback; any other exception is a bug and always keeps it.
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
from pathlib import Path

from rich.console import Console
from rich.text import Text

from pipeline.clusters import CLUSTERS
from pipeline.errors import FactoryError
from pipeline.paths import find_root
from pipeline.runner import NO_WORKERS_TIMEOUT_ENV, NO_WORKERS_TIMEOUT_S, SCHEDULER_ENV

EXIT_USER_ERROR = 2
DEBUG_ENV = "OUTCOME_DEBUG"  # 1: tracebacks for user errors too, as --debug

_FOLDER_ADVICE = "make it writable for this user, or set a different --root"
_DISK_ADVICE = "the disk is full: free space or set a different --root"
# errno -> what to do, for the OSErrors that the machine causes and the user can fix.
OS_ADVICE = {
    errno.EACCES: f"this user may not write or read it: {_FOLDER_ADVICE}",
    errno.EPERM: f"the file or folder is immutable or protected: {_FOLDER_ADVICE}",
    errno.EROFS: f"the output folder is read-only: {_FOLDER_ADVICE}",
    errno.ENOSPC: _DISK_ADVICE,
    errno.EDQUOT: "the disk quota is used up: free space or set a different --root",
    errno.EFBIG: "the file system refuses a file this large: set a different --root",
    errno.EMFILE: "too many open files: raise the limit (ulimit -n) or use fewer --workers",
    errno.ENFILE: "too many open files on the machine: close some programs or use fewer --workers",
    errno.ENAMETOOLONG: "a path is too long for the file system: use a shorter --root",
}


def os_error_line(error: OSError, root: Path | None = None) -> str | None:
    """``FILE: REASON (what to do)`` for an OSError that the machine causes; None for others.

    An error without a file name (a write that ran out of space) names ``root``, the folder
    the command writes below, instead.
    """
    advice = OS_ADVICE.get(error.errno)
    if advice is None:
        return None
    where = error.filename if error.filename is not None else error.filename2
    place = os.fsdecode(where) if where is not None else (f"{root} (writing below it)" if root is not None else None)
    reason = error.strerror or os.strerror(error.errno)
    return (f"{place}: " if place is not None else "") + f"{reason} ({advice})"


def _root_of(args: argparse.Namespace) -> Path | None:
    """The project root a command works in, for messages; None when it cannot be told."""
    try:
        return (getattr(args, "root", None) or find_root()).resolve()
    except OSError:
        return None


def _debugging(args: argparse.Namespace) -> bool:
    return bool(getattr(args, "debug", False)) or os.environ.get(DEBUG_ENV, "") not in ("", "0")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="outcome",
        description="outcome-factory: simulated task outcomes, failure modes, depth images and outcome models.",
        epilog="Run 'outcome COMMAND --help' for a command's options. 'dvc repro' runs the whole pipeline.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = commands.add_parser("run", help="run one pipeline stage (what dvc.yaml calls)",
                              description="Run one stage of the pipeline with optional parameter overrides.")
    run.add_argument("stage", help="stage name (see 'outcome list')")
    run.add_argument("--task", help="task name, e.g. cuboid_placement (see 'outcome list')")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a params.yaml value by its dotted key, e.g. tasks.cuboid_placement.episodes=100 "
                          "(repeatable; VALUE is YAML)")
    run.add_argument("--variant", default=None, metavar="NAME",
                     help="train or evaluate the model variant NAME of train.variants instead of the task's own model; "
                          "assemble (stage ensemble) or evaluate the ensemble NAME of train.ensembles")
    run.add_argument("--workers", type=int, default=None,
                     help="dask worker processes of the local cluster (default: one per core; 0: run in this process)")
    run.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help=f"run on an existing dask.distributed scheduler, tcp://HOST:PORT (default: ${SCHEDULER_ENV}, "
                          "else a local cluster)")
    run.add_argument("--cluster", default=None, choices=CLUSTERS,
                     help="start the workers as batch jobs: slurm (dask-jobqueue; --workers N jobs, default 1; "
                          "job settings from dask's jobqueue.slurm configuration)")
    run.add_argument("--no-workers-timeout", type=float, default=None, metavar="SECONDS",
                     help=f"fail when the cluster has had no worker for SECONDS (default: ${NO_WORKERS_TIMEOUT_ENV}, "
                          f"else {NO_WORKERS_TIMEOUT_S:g})")
    run.add_argument("--root", type=Path, default=None, metavar="DIR",
                     help="project root holding params.yaml; outputs go under DIR/datasets and DIR/models "
                          "(default: the nearest folder with dvc.yaml or params.yaml)")
    run.add_argument("--params", type=Path, default=None, metavar="FILE",
                     help="parameter file (default: ROOT/params.yaml)")

    show = commands.add_parser("show", help="schema, provenance and row counts of an artefact",
                               description="Describe a Parquet or MCAP artefact, or every artefact in a folder.")
    show.add_argument("path", type=Path)

    verify = commands.add_parser(
        "verify", help="read every byte of the artefacts: manifests, page and chunk checksums, provenance chain",
        description="Check artefact folders against their manifests (every file present, none extra, sha256 equal), "
                    "decode every Parquet page and MCAP chunk with its checksum, and check that every artefact's "
                    "recorded inputs are still on disk unchanged. Prints one line per problem; exit status 1 if any.")
    verify.add_argument("paths", type=Path, nargs="*", metavar="PATH", help="artefact files or folders")
    verify.add_argument("--all", action="store_true", help="every artefact under ROOT/datasets and ROOT/models")
    verify.add_argument("--root", type=Path, default=None, metavar="DIR", help="project root (default: found from cwd)")

    commands.add_parser("list", help="registered stages, tasks and models, with the modules that define them")

    dvc_yaml = commands.add_parser(
        "dvc-yaml", help="dvc.yaml as the stage catalogue makes it (print, --check or --write)",
        description="Generate dvc.yaml from the stage declarations (stages/<family>/__init__.py) and the code "
                    "each stage imports. Without options it prints the file.")
    mode = dvc_yaml.add_mutually_exclusive_group()
    mode.add_argument("--write", action="store_true", help="write ROOT/dvc.yaml")
    mode.add_argument("--check", action="store_true",
                      help="exit with status 1 when ROOT/dvc.yaml differs from the generated one")

    def task_command(name: str, help_text: str) -> argparse.ArgumentParser:
        sub = commands.add_parser(name, help=help_text, description=help_text[0].upper() + help_text[1:] + ".")
        sub.add_argument("task", help="task name, e.g. cuboid_placement")
        sub.add_argument("--root", type=Path, default=None, metavar="DIR", help="project root (default: found from cwd)")
        return sub

    task_command("modes", "table of a task's modes: key, size, share, what sets it apart, corrective action")
    label = task_command("label", "attach a corrective action to a mode in labels/TASK.yaml")
    label.add_argument("mode", help="mode key (see 'outcome modes TASK')")
    label.add_argument("action", help='corrective action, e.g. "push towards the centre of the container"')
    label.add_argument("--primitive", default=None, metavar="NAME",
                       help="the corrective-action primitive that does it (one of actions.candidates.TASK in "
                            "params.yaml; docs/actions.md), e.g. push_towards_centre")
    report = task_command("report", "write an HTML page of every mode with example scenes, for labellers")
    report.add_argument("--out", type=Path, default=None, help="output file (default: ROOT/reports/TASK.html)")
    report.add_argument("--examples", type=int, default=8, help="example pictures per mode (default: 8)")
    scores = commands.add_parser(
        "scores", help="every trained model's scores on its validation set and each family of the robustness suite",
        description="Table of the evaluated models (models/*/metrics.json): the headline score and the worst mode's "
                    "recall on the validation set, the second test set and every family of evaluate.shifts.")
    scores.add_argument("--task", default=None, help="only this task's models")
    scores.add_argument("--root", type=Path, default=None, metavar="DIR", help="project root (default: found from cwd)")
    scores.add_argument("--json", action="store_true", help="print one JSON object: model -> set -> score")
    scores.add_argument("--per-mode", action="store_true",
                        help="also every model's recall and precision per mode, with 95 %% intervals and counts")
    predict = commands.add_parser("predict", help="mode probabilities and corrective action of a depth image",
                                  description="Classify a depth image with a trained model and print the corrective action.")
    predict.add_argument("model", type=Path, help="checkpoint, e.g. models/cuboid_placement_single/model.pt")
    predict.add_argument("image", type=Path,
                         help="16-bit PNG depth (see --scale) or .npy of metres (H x W or H x W x 1), at least the "
                              "model's input size")
    predict.add_argument("--scale", type=float, default=0.001, help="metres per PNG unit (default 0.001: millimetres)")
    predict.add_argument("--intrinsics", default=None, metavar="FX,FY,CX,CY",
                         help="camera intrinsics in pixels (default: the training camera's)")
    predict.add_argument("--crop", default=None, metavar="U,V,W,H", help="crop in image pixels (default: centred)")
    predict.add_argument("--before", type=Path, default=None, metavar="IMAGE",
                         help="depth image of the same view before the placement (models reading the 'change' channel)")
    predict.add_argument("--container", type=Path, default=None, metavar="FILE",
                         help="JSON {\"pose_in_camera\": 4x4, \"inner_size_m\": [L, W, H]}: the container's inner box "
                              "in the camera frame, metres (models reading the 'container_distance' channel)")
    predict.add_argument("--labels", type=Path, default=None,
                         help="labels file (default: labels/TASK.yaml of the project the model was trained in, "
                              "else of ROOT)")
    predict.add_argument("--root", type=Path, default=None, metavar="DIR")
    predict.add_argument("--json", action="store_true", help="print one JSON object")
    debug_help = f"print the full traceback of an error (also ${DEBUG_ENV}=1)"
    parser.add_argument("--debug", action="store_true", help=debug_help)
    for sub in commands.choices.values():  # 'outcome run ... --debug' works as well as 'outcome --debug run ...'
        sub.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=debug_help)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``outcome`` console script."""
    args = _parser().parse_args(argv)
    console = Console(stderr=True)
    out = Console()
    try:
        # Each command imports what it needs here, not at the top: 'outcome show' or
        # 'outcome --help' need not pay for MuJoCo and torch.
        if args.command == "run":
            from cli.run import run_stage

            run_stage(args, console)
        elif args.command == "show":
            from cli.show import show

            show(args.path, out)
        elif args.command == "verify":
            from cli.verify import verify_command

            return verify_command(args.paths, args.all, (args.root or find_root()).resolve(), out, console)
        elif args.command == "list":
            from cli.listing import list_command

            list_command(out)
        elif args.command == "dvc-yaml":
            from cli.dvc_yaml import dvc_yaml_command

            return dvc_yaml_command(find_root().resolve(), args.write, args.check, out)
        elif args.command == "predict":
            from cli.predict import predict, print_prediction, warn_unlabelled

            root = (args.root or find_root()).resolve()
            result = predict(args.model, args.image, args.scale, args.intrinsics, args.crop, args.labels, root,
                             before_path=args.before, container_path=args.container)
            warn_unlabelled(result, console)
            print_prediction(result, args.json, out)
        elif args.command == "scores":
            from cli.scores import scores_command

            scores_command((args.root or find_root()).resolve(), args.task, args.json, out, args.per_mode)
        elif args.command == "report":
            from cli.report import report_command

            report_command((args.root or find_root()).resolve(), args.task, args.out, args.examples, console)
        else:
            from cli.labelling import label_command, modes_command

            root = (args.root or find_root()).resolve()
            if args.command == "modes":
                modes_command(root, args.task, out)
            else:
                label_command(root, args.task, args.mode, args.action, out, args.primitive)
    except FactoryError as error:
        if _debugging(args):
            raise
        console.print(Text.assemble(("error: ", "bold red"), str(error)), soft_wrap=True)
        return EXIT_USER_ERROR
    except OSError as error:
        line = os_error_line(error, _root_of(args))
        if line is None or _debugging(args):
            raise
        console.print(Text.assemble(("error: ", "bold red"), line), soft_wrap=True)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        console.print(Text("interrupted", style="red"))
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
