"""``t6d doctor``: one screen that says what this installation is and what it found -- to paste
into an issue. Versions (Python, torch with its build and device, MuJoCo, Gymnasium), the OpenGL
backend that rendered a test frame and its time, the data roots (object meshes, MuJoCo Menagerie)
or the stand-ins in use, the shipped checkpoint, the cache folder and its size.

Each line is ``name  value``; a line that needs attention is marked ``!`` (broken) or ``~``
(works, with a cost or a stand-in) and is followed by a ``fix:`` line. Exit status 1 when a
line is broken, else 0.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass

EGL_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0"  # what setup.sh installs

# Rendered in a child process: MuJoCo reads MUJOCO_GL when imported and an OpenGL context does not
# survive much, so the probe sees exactly what a fresh `t6d bench` would.
RENDER_PROBE = """
import time
import mujoco
model = mujoco.MjModel.from_xml_string(
    "<mujoco><worldbody><light pos='0 0 1'/><geom type='sphere' size='0.1'/>"
    "<camera name='c' pos='0 -0.6 0.3' xyaxes='1 0 0 0 0.45 0.9'/></worldbody></mujoco>")
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)
renderer = mujoco.Renderer(model, 480, 640)
start = time.perf_counter()
renderer.update_scene(data, camera="c")
image = renderer.render()
ms = 1000 * (time.perf_counter() - start)
try:
    from OpenGL import GL
    name = (GL.glGetString(GL.GL_RENDERER) or b"").decode()
except Exception:
    name = ""
renderer.close()
assert image.shape == (480, 640, 3) and image.max() > 0, "a blank frame"
print(f"{ms:.1f}|{name}")
"""


@dataclass(frozen=True)
class Line:
    """One line of the report: ``status`` "ok", "~" (works, at a cost or with a stand-in) or "!" (broken)."""

    name: str
    value: str
    status: str = "ok"
    fix: str = ""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--no-render", action="store_true", help="skip the test frame (no OpenGL context)")


def run(args: argparse.Namespace) -> int:
    lines = [python_line(), *torch_lines(), version_line("mujoco"), version_line("gymnasium")]
    if not args.no_render:
        lines.append(render_line())
    lines += [meshes_line(), *menagerie_lines(), checkpoint_line(), cache_line()]
    width = max(len(line.name) for line in lines)
    for line in lines:
        mark = {"ok": " ", "~": "~", "!": "!"}[line.status]
        print(f"{mark} {line.name:<{width}}  {line.value}")
        if line.fix:
            print(f"  {'':<{width}}  fix: {line.fix}")
    return 1 if any(line.status == "!" for line in lines) else 0


def python_line() -> Line:
    return Line("python", f"{platform.python_version()} ({sys.executable})")


def version_line(package: str) -> Line:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return Line(package, version(package))
    except PackageNotFoundError:
        return Line(package, "not installed", "!", "bash setup.sh (or pip install -e .)")


def torch_lines() -> list[Line]:
    try:
        import torch
    except ImportError as e:
        return [Line("torch", f"cannot be imported ({e})", "!", "bash setup.sh")]
    cuda = torch.version.cuda
    build = f"CUDA {cuda} build" if cuda else "CPU build"
    lines = [Line("torch", f"{torch.__version__} ({build}, {torch.get_num_threads()} threads)")]
    if torch.cuda.is_available():
        lines.append(Line("device", f"cuda: {torch.cuda.get_device_name(0)} (--device cuda)"))
    elif cuda:
        lines.append(Line("device", "cpu only: this CUDA build finds no GPU, its nvidia-* libraries go unused", "~",
                          "bash setup.sh installs the CPU build when PyTorch's CPU index is reachable "
                          "(T6D_TORCH_CPU_INDEX names another)"))
    else:
        lines.append(Line("device", "cpu"))
    return lines


def render_line() -> Line:
    backend = os.environ.get("MUJOCO_GL", "")
    label = f"MUJOCO_GL={backend}" if backend else "MUJOCO_GL unset"
    fix = (f"export MUJOCO_GL=egl (headless; needs {EGL_PACKAGES}: bash setup.sh installs them), or glfw with a "
           "display, or osmesa")
    try:
        out = subprocess.run([sys.executable, "-c", RENDER_PROBE], capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return Line("rendering", f"{label}: no test frame within 120 s", "!", fix)
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["no output"])[-1]
        return Line("rendering", f"{label}: no test frame ({last})", "!", fix)
    ms, _, name = out.stdout.strip().rpartition("\n")[-1].partition("|")
    return Line("rendering", f"{label}: a 640x480 test frame in {float(ms):.0f} ms" + (f" on {name}" if name else ""))


def meshes_line() -> Line:
    from sim.errors import SimError
    from sim.objects import MODELS_ENV_VAR, ObjectLibrary

    path = os.environ.get(MODELS_ENV_VAR)
    fix = (f"export {MODELS_ENV_VAR}=/path/to/models (a BOP ycbv/models folder, a YCB-Video models/ folder, or a "
           "folder with a manifest.json such as ../shared/ycb)")
    if not path:
        n = len(ObjectLibrary.standins())
        return Line("object meshes", f"{n} primitive stand-ins ({MODELS_ENV_VAR} unset)", "~", fix)
    start = time.perf_counter()
    try:
        library = ObjectLibrary.load(path)
    except (SimError, OSError, ValueError) as e:
        return Line("object meshes", f"{MODELS_ENV_VAR}={path}: unreadable ({e})", "!", fix)
    return Line("object meshes", f"{len(library)} objects from {path} ({time.perf_counter() - start:.1f} s to load)")


def menagerie_lines() -> list[Line]:
    from envs.errors import MenagerieNotFoundError
    from envs.robots.menagerie import FRANKA_PANDA, MENAGERIE_ENV_VAR, ROBOTIQ_2F85, resolve_robot_folder

    fix = (f"export {MENAGERIE_ENV_VAR}=/path/to/mujoco_menagerie (a MuJoCo Menagerie checkout holding "
           f"{ROBOTIQ_2F85}/ and {FRANKA_PANDA}/, such as ../shared/menagerie)")
    lines = []
    for robot, name, missing in ((ROBOTIQ_2F85, "gripper", "the built-in parallel jaw in use (Menagerie's 2F-85 "
                                  "not found)"),
                                 (FRANKA_PANDA, "panda", "not found: --robot panda and --gripper franka_hand "
                                  "unavailable")):
        try:
            also = " (the Panda and the Franka Hand)" if robot == FRANKA_PANDA else ""
            lines.append(Line(name, f"Menagerie {robot} at {resolve_robot_folder(robot)}{also}"))
        except MenagerieNotFoundError:
            said = any(line.fix == fix for line in lines)
            lines.append(Line(name, missing, "~", "as above" if said else fix))
    return lines


def checkpoint_line() -> Line:
    from t6d.errors import T6DError
    from t6d.shipped import SHIPPED_NAME, shipped_card, shipped_paths

    try:
        card = shipped_card()
    except T6DError as e:
        return Line("checkpoint", str(e), "!", "reinstall the package (pip install -e .): its t6d/weights/ is incomplete")
    objects = ", ".join(f"{i} {n}" for i, n in sorted((int(k), v) for k, v in card.get("objects", {}).items()))
    size = shipped_paths()[0].stat().st_size / 2**20
    return Line("checkpoint", f"{SHIPPED_NAME} ({size:.1f} MB; objects {objects}; score threshold "
                              f"{card.get('score_threshold', 'n/a')})")


def cache_line() -> Line:
    from sim.cache import CACHE_ENV_VAR, cache_dir

    root = cache_dir()
    files = [p for p in root.rglob("*") if p.is_file()] if root.is_dir() else []
    size = sum(p.stat().st_size for p in files) / 2**20
    where = f"{root} ({CACHE_ENV_VAR} moves it)"
    return Line("cache", f"{where}: {len(files)} files, {size:.1f} MB" if files else f"{where}: empty")
