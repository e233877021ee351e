"""The ``t6d`` command line: one entry point, one verb per job.

Each verb lives in its own module exposing ``add_arguments(parser)`` and ``run(args) -> int``.
Verb modules keep their heavy imports (torch, MuJoCo) inside ``run`` so that ``t6d --help``
stays fast.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from types import ModuleType

from cli import bench, doctor, generate, info, serve, train, viz
from cli import eval as eval_verb
from t6d import __version__

# verb -> (module that implements it, one-line help)
VERBS: dict[str, tuple[ModuleType, str]] = {
    "info": (info, "print the model configuration and parameter counts"),
    "generate": (generate, "write a synthetic BOP dataset of settled, rendered YCB scenes"),
    "train": (train, "train T6D-Direct on a BOP-format dataset"),
    "eval": (eval_verb, "score a trained model on a BOP split: AUC of ADD-S / ADD(-S), BOP CSV, timing"),
    "bench": (bench, "the pose-to-task benchmark: grasp success next to ADD/ADD-S, per object"),
    "serve": (serve, "serve an estimator over ZeroMQ for --estimator remote:tcp://HOST:PORT"),
    "doctor": (doctor, "one screen to paste into an issue: versions, rendering, data roots, checkpoint, cache"),
    "viz": (viz, "write decoder cross-attention and encoder self-attention maps of an image as PNGs"),
}


class OneLineParser(argparse.ArgumentParser):
    """Reports a bad argument in one line on stderr (argparse's own message, no usage block),
    exit status 2; the verbs' sub-parsers inherit it."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="t6d",
        description="t6d-grasp: 6D pose estimation (T6D-Direct) scored by ADD/ADD-S/AUC "
        "and by whether the grasp it drives lifts the object.",
    )
    parser.add_argument("--version", action="version", version=f"t6d-grasp {__version__}")
    subparsers = parser.add_subparsers(dest="verb", metavar="VERB")
    for verb, (module, help_text) in VERBS.items():
        sub = subparsers.add_parser(verb, help=help_text, description=help_text)
        module.add_arguments(sub)
        sub.set_defaults(func=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    # Headless rendering by default (MuJoCo finds no OpenGL platform without one); set
    # MUJOCO_GL yourself for another backend (glfw with a display, osmesa).
    os.environ.setdefault("MUJOCO_GL", "egl")
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except OSError as e:
        path = user_path_of(e, args)
        if path is None:
            raise  # not about a path the user gave: a bug to see in full
        print(f"t6d {args.verb}: {e.strerror or e}: {path}", file=sys.stderr)
        return 2


def user_path_of(error: OSError, args: argparse.Namespace) -> str | None:
    """The path of ``error`` when it is one the user gave on the command line (an argument's
    value) or lies inside one, else None: an ``OSError`` on any other path (a cache, the
    package's own files) is a bug of the project's and is not turned into a one-liner."""
    from pathlib import Path

    given = [Path(v).absolute() for v in vars(args).values() if isinstance(v, str) and v and "\0" not in v]
    for name in (error.filename, error.filename2):
        if not isinstance(name, (str, os.PathLike)):
            continue
        path = Path(os.fsdecode(name)).absolute()
        if any(path == g or g in path.parents for g in given):
            return str(name)
    return None


if __name__ == "__main__":
    sys.exit(main())
