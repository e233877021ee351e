"""Argument types of the ``t6d`` verbs (``type=`` of ``argparse``) that belong to the command line:
the robot and gripper words, the target motion, the output folder; a bad value is refused by the
parser in one line before any work. The numeric ones are ``sim.values``'s (re-exported here), so
the options a type declares below ``cli`` parse with the same functions."""

from __future__ import annotations

import argparse
from pathlib import Path

from sim.values import finite_float, int_pair, int_range, non_negative_int, positive_float, positive_int


def rgb_noise_choice(text: str) -> str:
    """A ``--rgb-noise`` value (``sim.rgb_noise.parse_rgb_noise``) -> its canonical label
    (``d435``, ``d435+jpeg:90``, ``off``)."""
    from sim.rgb_noise import rgb_noise_label

    try:
        return rgb_noise_label(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


rgb_noise_choice.__name__ = "RGB noise"


def writable_folder(path: str) -> Path:
    """Create the output folder ``path`` (and its parents) and check that files can be written
    in it, before a verb does any work; an ``OSError`` naming ``path`` otherwise (which
    ``cli.main.main`` prints in one line)."""
    import errno
    import os
    import tempfile

    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise OSError(errno.ENOTDIR, "exists and is not a folder", os.fspath(path))
    folder.mkdir(parents=True, exist_ok=True)
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as e:
        raise OSError(e.errno or errno.EACCES, f"cannot write in the folder ({e.strerror or e})", os.fspath(path)) from e
    return folder


__all__ = ["finite_float", "writable_folder", "int_pair", "int_range", "non_negative_int", "positive_float", "positive_int"]


def deprecated(old: str, new: str) -> None:
    """The one-line notice of an old spelling that still works (stderr, once per use)."""
    import sys

    print(f"t6d: {old} is deprecated; say {new}", file=sys.stderr)


def robot_choice(text: str) -> str:
    """``--robot floating|panda`` -> ``envs.world_config.WorldConfig.robot``; the old ``2f85`` (the
    floating hand) still works, with a notice."""
    from envs.robots.gripper import ROBOT_WORDS

    if text in ROBOT_WORDS:
        return ROBOT_WORDS[text]
    if text == "2f85":
        deprecated("--robot 2f85", "--robot floating (the same free-floating 2F-85)")
        return "2f85"
    raise argparse.ArgumentTypeError(f"expected one of {', '.join(ROBOT_WORDS)}, found {text!r}")


def gripper_choice(text: str) -> tuple[str, str | None]:
    """``--gripper MODEL`` -> ``(model, None)``; the old ``--gripper auto|menagerie|builtin``,
    which named where the model comes from, -> ``("2f85", source)`` with a notice naming
    ``--gripper-source``."""
    from envs.robots.gripper import GRIPPER_CHOICES, GRIPPER_MODELS

    if text in GRIPPER_MODELS:
        return text, None
    if text in GRIPPER_CHOICES:
        deprecated(f"--gripper {text}", f"--gripper-source {text} (--gripper names the model: "
                                        f"{', '.join(GRIPPER_MODELS)})")
        return GRIPPER_MODELS[0], text
    raise argparse.ArgumentTypeError(f"expected one of {', '.join(GRIPPER_MODELS)} (where its model comes from is "
                                     f"--gripper-source {'|'.join(GRIPPER_CHOICES)}), found {text!r}")


def gripper_source(args: argparse.Namespace) -> str:
    """Where the gripper's model comes from: ``--gripper-source``, or an old ``--gripper``
    spelling, else ``auto``; a ``ValueError`` when the two say different things."""
    legacy = args.gripper[1]
    if args.gripper_source and legacy and args.gripper_source != legacy:
        raise ValueError(f"--gripper {legacy} and --gripper-source {args.gripper_source} disagree: give "
                         "--gripper-source alone")
    return args.gripper_source or legacy or "auto"
