"""setup.sh's choice of torch build (``--print-plan``: the plan, nothing installed): PyTorch's CPU
index on a machine without an NVIDIA GPU, PyPI's build with a GPU, with ``--cuda``, or when the
index cannot be reached; and the plan's torch command really takes the CPU build from such an
index (pip resolves it, ``--dry-run``, against local indexes only)."""

from __future__ import annotations

import base64
import hashlib
import http.server
import os
import shlex
import socket
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


GPU_LISTED = "#!/bin/sh\necho 'GPU 0: NVIDIA A100-SXM4-40GB (UUID: GPU-0000)'\n"
NO_DRIVER = ("#!/bin/sh\necho 'NVIDIA-SMI has failed because it could not communicate with the NVIDIA driver.' >&2\n"
             "exit 9\n")


def plan(tmp_path: Path, *args: str, index: str | None = None, nvidia_smi: str | None = None) -> subprocess.CompletedProcess:
    """``setup.sh --print-plan ARGS`` with ``index`` as the CPU index and, when given, a stub
    ``nvidia-smi`` of that script first on the PATH."""
    env = dict(os.environ, PYTHON=sys.executable)
    env.pop("T6D_TORCH_CPU_INDEX", None)
    if index is not None:
        env["T6D_TORCH_CPU_INDEX"] = index
    if nvidia_smi is not None:
        stub = tmp_path / "bin"
        stub.mkdir(exist_ok=True)
        (stub / "nvidia-smi").write_text(nvidia_smi)
        (stub / "nvidia-smi").chmod(0o755)
        env["PATH"] = f"{stub}{os.pathsep}{env['PATH']}"
    return subprocess.run(["bash", str(ROOT / "setup.sh"), "--print-plan", *args], capture_output=True, text=True,
                          env=env, timeout=60)


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # nothing listens there once closed


def fake_wheel(folder: Path, version: str) -> Path:
    """A minimal valid wheel named torch ``version`` (pip reads its metadata, installs nothing)."""
    folder.mkdir(parents=True, exist_ok=True)
    name = f"torch-{version}-py3-none-any.whl"
    dist = f"torch-{version}.dist-info"
    files = {f"{dist}/METADATA": f"Metadata-Version: 2.1\nName: torch\nVersion: {version}\n",
             f"{dist}/WHEEL": "Wheel-Version: 1.0\nGenerator: test\nRoot-Is-Purelib: true\nTag: py3-none-any\n"}
    record = []
    for path, text in files.items():
        digest = base64.urlsafe_b64encode(hashlib.sha256(text.encode()).digest()).rstrip(b"=").decode()
        record.append(f"{path},sha256={digest},{len(text)}")
    files[f"{dist}/RECORD"] = "\n".join(record + [f"{dist}/RECORD,,"]) + "\n"
    with zipfile.ZipFile(folder / name, "w") as z:
        for path, text in files.items():
            z.writestr(path, text)
    (folder / "index.html").write_text(f'<a href="{name}">{name}</a>\n')
    return folder / name


def test_no_gpu_and_a_reachable_cpu_index_plans_the_cpu_build(tmp_path):
    fake_wheel(tmp_path / "cpu" / "torch", "2.13.0+cpu")
    out = plan(tmp_path, index=(tmp_path / "cpu").as_uri())
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == f"torch: the CPU build from {(tmp_path / 'cpu').as_uri()}"
    assert f"--extra-index-url {(tmp_path / 'cpu').as_uri()}" in lines[1] and lines[1].endswith(" torch")
    assert "-c constraints.txt" in lines[2] and "--extra-index-url" not in lines[2]


def test_the_plans_torch_command_takes_the_cpu_build_over_pypis_plain_one(tmp_path):
    """PyPI stands in as a local index holding the plain 2.13.0 (the CUDA build's version); the CPU
    index holds 2.13.0+cpu: pip resolves the plan's own command to the CPU build."""
    fake_wheel(tmp_path / "pypi" / "torch", "2.13.0")
    fake_wheel(tmp_path / "cpu" / "torch", "2.13.0+cpu")
    out = plan(tmp_path, index=(tmp_path / "cpu").as_uri())
    torch_cmd = shlex.split(out.stdout.splitlines()[1])
    env = {k: v for k, v in os.environ.items() if not k.startswith("PIP_")}
    env.update(PIP_CONFIG_FILE=os.devnull, PIP_NO_CACHE_DIR="1")  # nothing but the two local indexes
    resolved = subprocess.run([sys.executable, *torch_cmd[1:], "--index-url", (tmp_path / "pypi").as_uri(),
                               "--dry-run", "--ignore-installed", "--no-deps", "--quiet", "--report", "-"],
                              cwd=ROOT, capture_output=True, text=True, env=env, timeout=120)
    assert resolved.returncode == 0, resolved.stderr
    assert '"version": "2.13.0+cpu"' in resolved.stdout


def test_cpu_index_on_a_loopback_http_server_is_probed_and_planned(tmp_path):
    fake_wheel(tmp_path / "cpu" / "torch", "2.13.0+cpu")
    handler = lambda *a, **k: http.server.SimpleHTTPRequestHandler(*a, directory=str(tmp_path / "cpu"), **k)  # noqa: E731
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        url = f"http://127.0.0.1:{server.server_address[1]}"
        out = plan(tmp_path, index=url)
    finally:
        server.shutdown()
        server.server_close()
    assert out.stdout.splitlines()[0] == f"torch: the CPU build from {url}", out.stderr
    assert out.stderr == ""


def test_an_unreachable_cpu_index_falls_back_to_pypi_in_one_line(tmp_path):
    url = f"http://127.0.0.1:{closed_port()}/whl/cpu"
    start = time.monotonic()
    out = plan(tmp_path, index=url)
    assert time.monotonic() - start < 30  # a short probe, no retries
    assert out.returncode == 0
    assert out.stdout.splitlines()[0] == "torch: PyPI's build"
    assert "--extra-index-url" not in out.stdout
    assert len(out.stderr.strip().splitlines()) == 1 and url in out.stderr and "cannot be reached" in out.stderr


@pytest.mark.parametrize("how", ["gpu", "--cuda"])
def test_a_gpu_or_cuda_keeps_pypis_build(tmp_path, how):
    fake_wheel(tmp_path / "cpu" / "torch", "2.13.0+cpu")  # reachable, and still not used
    out = plan(tmp_path, *(["--cuda"] if how == "--cuda" else []), index=(tmp_path / "cpu").as_uri(),
               nvidia_smi=GPU_LISTED if how == "gpu" else None)
    first = out.stdout.splitlines()[0]
    assert first == ("torch: PyPI's build (an NVIDIA GPU is present)" if how == "gpu" else "torch: PyPI's build (--cuda)")
    assert "--extra-index-url" not in out.stdout and out.stderr == ""


def test_a_cuda_toolkit_alone_is_no_gpu(tmp_path):
    """``nvidia-smi`` present but listing no GPU (a driver-less toolkit install): the CPU build."""
    fake_wheel(tmp_path / "cpu" / "torch", "2.13.0+cpu")
    out = plan(tmp_path, index=(tmp_path / "cpu").as_uri(), nvidia_smi=NO_DRIVER)
    assert out.stdout.startswith("torch: the CPU build from "), out.stdout + out.stderr


def test_an_unknown_option_is_refused_in_one_line(tmp_path):
    out = plan(tmp_path, "--gpu")
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and "--gpu" in out.stderr
