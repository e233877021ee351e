"""Finding MuJoCo Menagerie robot folders (never copied into this repository).

Order: an explicit path, ``$MENAGERIE_ROOT/<robot_name>/``, then the ``mujoco_menagerie``
package's own lookup (which reads ``MENAGERIE_ROOT`` itself or downloads on first use --
there is no internet on the CI machine, so a failure there is reported, not raised through).
A folder counts as found only when its main XML is on disk. When the 2F-85 is not found,
``envs.robots.gripper.resolve_gripper("auto")`` falls back to the built-in parallel-jaw gripper of
``envs.robots.builtin_gripper``; the Panda has no fallback.
"""

from __future__ import annotations

import os
from pathlib import Path

from envs.errors import MenagerieNotFoundError

MENAGERIE_ENV_VAR = "MENAGERIE_ROOT"
ROBOTIQ_2F85 = "robotiq_2f85"
FRANKA_PANDA = "franka_emika_panda"
# The file each robot folder must hold for us to accept it.
_MAIN_XML = {ROBOTIQ_2F85: "2f85.xml", FRANKA_PANDA: "panda.xml"}


def _check(folder: Path, robot_name: str) -> bool:
    return (folder / _MAIN_XML.get(robot_name, "")).is_file() if robot_name in _MAIN_XML else folder.is_dir()


def resolve_robot_folder(robot_name: str, path: str | os.PathLike | None = None) -> Path:
    """The folder of Menagerie robot ``robot_name`` (e.g. ``"robotiq_2f85"``).

    Args:
        robot_name: Menagerie folder name.
        path: explicit folder (the robot folder itself, or a Menagerie root holding it).

    Raises:
        MenagerieNotFoundError: when no lookup finds the folder; the message lists what was tried.
    """
    tried: list[str] = []
    if path is not None:
        p = Path(path).expanduser()
        for cand in (p, p / robot_name):
            if _check(cand, robot_name):
                return cand.resolve()
        tried.append(f"explicit path {p} (no {_MAIN_XML.get(robot_name, robot_name)} in it or in {p / robot_name})")
    root = os.environ.get(MENAGERIE_ENV_VAR)
    if root:
        cand = Path(root).expanduser() / robot_name
        if _check(cand, robot_name):
            return cand.resolve()
        tried.append(f"${MENAGERIE_ENV_VAR}={root} (no {cand})")
    else:
        tried.append(f"${MENAGERIE_ENV_VAR} (unset)")
    try:
        import mujoco_menagerie  # type: ignore[import-not-found]
    except ImportError:
        tried.append("the mujoco_menagerie package (not installed)")
    else:
        try:
            cand = Path(_package_lookup(mujoco_menagerie, robot_name))
            if _check(cand, robot_name):
                return cand.resolve()
            tried.append(f"the mujoco_menagerie package (gave {cand}, which lacks the model)")
        except Exception as e:  # offline download failures, API differences between versions
            tried.append(f"the mujoco_menagerie package ({type(e).__name__}: {e})")
    raise MenagerieNotFoundError(
        f"MuJoCo Menagerie robot {robot_name!r} not found; tried: " + "; ".join(tried)
        + f". Fix: export {MENAGERIE_ENV_VAR}=/path/to/mujoco_menagerie (a checkout of "
        "https://github.com/google-deepmind/mujoco_menagerie, or ../shared/menagerie), "
        "or pass the folder explicitly."
    )


def _package_lookup(pkg, robot_name: str) -> str:
    """The package's folder for ``robot_name``, whatever its version calls the lookup."""
    for attr in ("get_model_path", "model_path", "get_path", "path"):
        fn = getattr(pkg, attr, None)
        if callable(fn):
            p = Path(fn(robot_name))
            return str(p.parent if p.is_file() else p)
    raise AttributeError("mujoco_menagerie has no known path lookup function")
