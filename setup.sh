#!/usr/bin/env bash
# Set up t6d-grasp on a fresh Debian/Ubuntu machine: the headless OpenGL libraries MuJoCo's
# renderer needs (Mesa EGL; a GPU driver's EGL works too), then torch, then the package itself.
#
#   bash setup.sh [--test] [--cuda] [--print-plan]
#
#   --test        also the test extra (pytest, ray, the linters the suite runs)
#   --cuda        keep PyPI's torch build (on Linux x86_64 a CUDA build, several GB) even without a GPU
#   --print-plan  say which torch build would be installed and the pip commands, install nothing
#
# Which torch build: PyPI serves torch's CUDA build on Linux (5 GB of libraries with the nvidia-*
# packages), which a machine without an NVIDIA GPU never loads. Without a GPU -- an NVIDIA driver
# (/proc/driver/nvidia/gpus) or an `nvidia-smi -L` that lists one; a CUDA toolkit alone is no GPU
# -- torch comes from PyTorch's own CPU wheel index, $T6D_TORCH_CPU_INDEX (default below), asked
# with a short timeout and no retries; when it cannot be reached this says so in one line and takes
# PyPI's build. The pip configuration's own indexes and find-links still apply on every branch.
set -euo pipefail
cd "$(dirname "$0")"

cpu_index="${T6D_TORCH_CPU_INDEX:-https://download.pytorch.org/whl/cpu}"
probe_seconds="${T6D_TORCH_INDEX_TIMEOUT:-5}"
extra="" want_cuda=0 plan_only=0
for arg in "$@"; do
  case "$arg" in
    --test) extra="[test]" ;;
    --cuda) want_cuda=1 ;;
    --print-plan) plan_only=1 ;;
    *) echo "setup.sh: unknown option $arg (valid: --test, --cuda, --print-plan)" >&2; exit 2 ;;
  esac
done
python="${PYTHON:-python3}"
command -v "$python" >/dev/null || python=python

has_nvidia_gpu() {
  compgen -G "/proc/driver/nvidia/gpus/*" >/dev/null && return 0
  command -v nvidia-smi >/dev/null && nvidia-smi -L 2>/dev/null | grep -q "^GPU " && return 0
  return 1
}

# The index answers when its torch/ page can be read within the timeout: a file:// index is a
# folder (pip reads its index.html), an http(s) one is asked once, no retries.
index_reachable() {
  "$python" - "$1" "$probe_seconds" <<'EOF'
import sys, urllib.request
from pathlib import Path
from urllib.parse import unquote, urlparse

url, timeout = sys.argv[1].rstrip("/") + "/torch/", float(sys.argv[2])
parts = urlparse(url)
if parts.scheme == "file":
    sys.exit(0 if Path(unquote(parts.path)).is_dir() else 1)
try:
    urllib.request.urlopen(urllib.request.Request(url, method="HEAD"), timeout=timeout).close()
except Exception:  # noqa: BLE001 - refused, timed out, no route, HTTP error: not reachable
    sys.exit(1)
EOF
}

torch_args=()
if [ "$want_cuda" = 1 ]; then
  build="PyPI's build (--cuda)"
elif has_nvidia_gpu; then
  build="PyPI's build (an NVIDIA GPU is present)"
elif index_reachable "$cpu_index"; then
  build="the CPU build from $cpu_index"
  torch_args=(--extra-index-url "$cpu_index")
else
  build="PyPI's build"
  echo "setup.sh: PyTorch's CPU index $cpu_index cannot be reached (within ${probe_seconds} s): installing PyPI's torch build, which may be a multi-GB CUDA build (set T6D_TORCH_CPU_INDEX to a reachable CPU index to avoid it)" >&2
fi
# torch first, on its own: a "+cpu" local version sorts above PyPI's plain one, so with the CPU
# index as an extra index pip takes the CPU build and everything else from the usual indexes.
torch_cmd=("$python" -m pip install -c constraints.txt "${torch_args[@]}" torch)
package_cmd=("$python" -m pip install -c constraints.txt -e ".${extra}")

if [ "$plan_only" = 1 ]; then
  echo "torch: $build"
  echo "${torch_cmd[*]}"
  echo "${package_cmd[*]}"
  exit 0
fi

egl_packages="libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0"
# --test: Debian's Chromium too, which opens report.html headless in the suite (tests/test_report_html.py)
[ -n "$extra" ] && egl_packages="$egl_packages chromium"
if command -v dpkg >/dev/null && ! dpkg -s $egl_packages >/dev/null 2>&1; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  if command -v apt-get >/dev/null; then
    export DEBIAN_FRONTEND=noninteractive
    $sudo apt-get update -qq
    $sudo apt-get install -y -qq $egl_packages
  else
    echo "setup.sh: install $egl_packages (headless OpenGL for MuJoCo; Chromium for the tests) with your package manager" >&2
  fi
fi

echo "setup.sh: torch: $build"
"${torch_cmd[@]}"
"${package_cmd[@]}"
