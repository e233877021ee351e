"""The Ray backend as it runs (issue #22): a two-node ``ray.cluster_utils.Cluster`` (one CPU per
node, every process on 127.0.0.1) runs the real ``t6d bench``, ``t6d bench --study tolerance``
and ``t6d generate --backend ray`` command lines, as a user would start them (a subprocess
``python -m cli.main ...``, which sends ``benchmark.worker.run_episode`` and
``sim.generate._work``), and their folders equal the local backend's (``scripts/compare_runs.py``:
records but for the timing fields, dataset files byte for byte). A node removed in the middle
of a run, and a driver killed in the middle of one, cost nothing.

Loopback only: this module sets ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` before Ray is imported
(the cluster's processes inherit it; the drivers set it themselves, ``sim.ray_pool``), and the
tests check that every node registers 127.0.0.1 and that every socket the cluster's processes,
the driver and its workers listen on is bound to a loopback address.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"  # before Ray is imported (sim.ray_pool)
ray = pytest.importorskip("ray")

ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent
LOOPBACK = "127.0.0.1"
# 2 estimators x 2 objects x 2 seeds: the oracle and a plug-in that reads the rendered images (its
# score is their mean) and raises on odd seeds (estimator_error records).
BENCH = ["--objects", "1,2", "--seeds", "2", "--estimator", "oracle,raising_estimator:make", "--gripper-source", "builtin"]
N_BENCH = 8
STUDY = ["--study", "tolerance", "--objects", "2", "--seeds", "1", "--gripper-source", "builtin"]
GENERATE = ["--images-per-scene", "2", "--max-objects", "3", "--no-shadows", "--seed", "5"]


def _compare_runs():
    spec = importlib.util.spec_from_file_location("compare_runs", ROOT / "scripts" / "compare_runs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.compare


compare = _compare_runs()


# -- the cluster and the drivers ----------------------------------------------------------
@pytest.fixture(scope="module")
def cluster():
    from ray.cluster_utils import Cluster

    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "node_ip_address": LOOPBACK,
                                                      "include_dashboard": False})
    c.add_node(num_cpus=1, node_ip_address=LOOPBACK)
    c.wait_for_nodes()
    yield c
    c.shutdown()


def _env() -> dict:
    """A driver's environment: the stand-ins, no Menagerie, the plug-in on the path."""
    env = {k: v for k, v in os.environ.items() if k not in ("T6D_MODELS_DIR", "MENAGERIE_ROOT", "RAY_ADDRESS")}
    env.update(MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), PYTHONPATH=os.pathsep.join([str(TESTS), str(ROOT)]))
    return env


def _start(verb: list[str], log: Path) -> subprocess.Popen:
    """``python -m cli.main VERB...`` in the background, its stdout and stderr into ``log``.*"""
    return subprocess.Popen([sys.executable, "-m", "cli.main", *verb], cwd=ROOT, env=_env(),
                            stdout=open(log.with_suffix(".out"), "w"), stderr=open(log.with_suffix(".err"), "w"))


def _finish(proc: subprocess.Popen, log: Path, timeout: float = 240) -> tuple[str, str]:
    assert proc.wait(timeout=timeout) == 0, log.with_suffix(".err").read_text()[-3000:]
    return log.with_suffix(".out").read_text(), log.with_suffix(".err").read_text()


def _run(verb: list[str], log: Path) -> tuple[str, str]:
    return _finish(_start(verb, log), log)


def _lines(out: Path) -> list[str]:
    path = out / "records.jsonl"
    return path.read_text().splitlines() if path.is_file() else []


def _wait_for_records(out: Path, n: int, proc: subprocess.Popen, timeout: float = 180) -> None:
    deadline = time.monotonic() + timeout
    while len([ln for ln in _lines(out) if ln.endswith("}")]) < n:
        assert proc.poll() is None, f"the driver ended (rc {proc.returncode}) before {n} records"
        assert time.monotonic() < deadline, f"fewer than {n} records after {timeout} s"
        time.sleep(0.1)


def _wait_for_workers(log: Path, proc: subprocess.Popen, timeout: float = 180) -> None:
    """Until the driver's pool says its workers are up (``ray: N workers on ...``)."""
    deadline = time.monotonic() + timeout
    while " workers on " not in log.with_suffix(".err").read_text():
        assert proc.poll() is None, f"the driver ended (rc {proc.returncode}): {log.with_suffix('.err').read_text()}"
        assert time.monotonic() < deadline, f"no workers after {timeout} s"
        time.sleep(0.1)


def _local(argv: list[str]) -> None:
    """The local backend's run, in this process (one worker), on the same stand-ins."""
    from cli.main import main

    with pytest.MonkeyPatch.context() as mp:
        mp.delenv("T6D_MODELS_DIR", raising=False)
        mp.delenv("MENAGERIE_ROOT", raising=False)
        assert main(argv) == 0


@pytest.fixture(scope="module")
def local_bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "bench"
    _local(["bench", "--out", str(out), *BENCH, "--workers", "1", "--no-progress"])
    return out


def _worker_nodes(err: str) -> list[str]:
    """The ``ray: N workers on IP (node ID) xK, ...`` line of a driver's stderr, as
    ``IP (node ID)`` per worker."""
    line = next(ln for ln in err.splitlines() if ln.startswith("ray: ") and " workers on " in ln)
    places = []
    for part in line.split(" workers on ", 1)[1].split(", "):
        where, _, count = part.rpartition(" x")
        places += [where] * int(count)
    return places


def _tasks_per_worker(err: str) -> list[int]:
    """The counts of the ``ray: N tasks ran on IP (node ID, pid P): K, ...`` line."""
    line = next(ln for ln in err.splitlines() if ln.startswith("ray: ") and " tasks ran on " in ln)
    return [int(k) for k in re.findall(r"pid \d+\): (\d+)", line)]


# -- loopback: sockets of a process tree ------------------------------------------------
def _children() -> dict[int, list[int]]:
    out: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            out.setdefault(ppid, []).append(int(entry.name))
    return out


def _tree(roots) -> set[int]:
    children, seen, todo = _children(), set(), list(roots)
    while todo:
        pid = todo.pop()
        if pid not in seen:
            seen.add(pid)
            todo += children.get(pid, [])
    return seen


def _alive(pids: set[int]) -> set[int]:
    """Those of ``pids`` still running (not ended, not zombies)."""
    out = set()
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            continue
        if state != "Z":
            out.add(pid)
    return out


def _address(hex_addr: str) -> str:
    ip, _ = hex_addr.split(":")
    raw = bytes.fromhex(ip)
    if len(raw) == 4:
        return socket.inet_ntop(socket.AF_INET, raw[::-1])
    return socket.inet_ntop(socket.AF_INET6, b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4)))


def _listening(pids: set[int]) -> dict[int, set[str]]:
    """pid -> the local addresses of its listening TCP sockets (``/proc/net/tcp{,6}``)."""
    by_inode = {}
    for table in ("tcp", "tcp6"):
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == "0A":  # LISTEN
                by_inode[fields[9]] = _address(fields[1])
    out: dict[int, set[str]] = {}
    for pid in pids:
        try:
            links = [os.readlink(f"/proc/{pid}/fd/{fd}") for fd in os.listdir(f"/proc/{pid}/fd")]
        except OSError:
            continue  # ended meanwhile
        found = {by_inode[link[8:-1]] for link in links if link.startswith("socket:[") and link[8:-1] in by_inode}
        if found:
            out[pid] = found
    return out


def _is_loopback(ip: str) -> bool:
    return ip.startswith("127.") or ip in ("::1", "::ffff:127.0.0.1")


def _cluster_pids(cluster) -> set[int]:
    roots = [info.process.pid for node in cluster.list_all_nodes() for infos in node.all_processes.values()
             for info in infos if info.process is not None]
    return _tree(roots)


# -- the tests ----------------------------------------------------------------------------
def test_loopback_addresses_are_told_apart():
    from sim.ray_pool import is_loopback

    assert all(map(is_loopback, [None, "local", "127.0.0.1:6379", "localhost:6379", "[::1]:6379"]))
    assert not any(map(is_loopback, ["10.0.0.5:6379", "ray-head:6379", "auto"]))


def test_t6d_bench_on_two_nodes_gives_the_local_records_on_the_loopback_only(cluster, local_bench, tmp_path):
    out = tmp_path / "ray"
    proc = _start(["bench", "--out", str(out), *BENCH, "--backend", "ray", "--ray-address", cluster.address],
                  tmp_path / "driver")
    _wait_for_workers(tmp_path / "driver", proc)
    sockets = _listening(_tree([proc.pid]) | _cluster_pids(cluster))  # driver, its workers, the nodes
    stdout, err = _finish(proc, tmp_path / "driver")
    assert len(sockets) >= 4 and all(_is_loopback(ip) for ips in sockets.values() for ip in ips), sockets
    places = _worker_nodes(err)
    assert len(places) == 2 and len(set(places)) == 2, places  # one worker on each node
    assert all(p.startswith(f"{LOOPBACK} (node ") for p in places), places
    per_worker = _tasks_per_worker(err)
    assert sum(per_worker) == N_BENCH and max(per_worker) > 1  # a worker keeps its process (and world)
    assert compare(local_bench, out) == []
    records = [json.loads(ln) for ln in _lines(out)]
    assert len(records) == N_BENCH == len({r["key"] for r in records})
    failed = [r for r in records if r["outcome"] == "estimator_error"]
    assert len(failed) == 2 and all("odd seed 1" in r["detail"] for r in failed)
    assert "episodes: 100%" in err and f"{N_BENCH}/{N_BENCH}" in err  # the tqdm bar
    assert "Traceback" not in err and "report:" in stdout


def test_the_local_default_is_a_new_instance_on_the_loopback_only(tmp_path):
    """``--backend ray`` without ``--ray-address``: a new local instance (not this module's
    cluster, which /tmp/ray/ray_current_cluster names), every socket of the driver's process
    tree on a loopback address, the instance gone with the run."""
    out = tmp_path / "ray"
    proc = _start(["bench", "--out", str(out), "--objects", "1,2", "--seeds", "1", "--estimator", "oracle",
                   "--gripper-source", "builtin", "--backend", "ray", "--workers", "2", "--no-progress"], tmp_path / "driver")
    _wait_for_workers(tmp_path / "driver", proc)
    tree = _tree([proc.pid])
    sockets = _listening(tree)
    _, err = _finish(proc, tmp_path / "driver")
    assert len(sockets) >= 4 and all(_is_loopback(ip) for ips in sockets.values() for ip in ips), sockets
    places = _worker_nodes(err)
    assert len(places) == 2 and len(set(places)) == 1 and places[0].startswith(LOOPBACK), places  # its one node
    deadline = time.monotonic() + 30
    while _alive(tree - {proc.pid}) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _alive(tree - {proc.pid})  # the instance stopped with the run
    assert len(_lines(out)) == 2


def test_the_nodes_registered_on_the_loopback(cluster):
    ray.init(address=cluster.address)
    try:
        alive = [n for n in ray.nodes() if n["Alive"]]
        assert len(alive) == 2 and {n["NodeManagerAddress"] for n in alive} == {LOOPBACK}
        assert ray.util.get_node_ip_address() == LOOPBACK  # this driver
    finally:
        ray.shutdown()


def test_a_worker_that_cannot_find_the_models_fails_its_episode_in_one_line(cluster, tmp_path):
    """What ``t6d bench`` runs (``run_benchmark``: ``run_episode`` after ``init_worker``), given a
    models folder the workers' node does not have."""
    from benchmark.grid import build_grid, estimator_specs
    from benchmark.run import run_benchmark
    from sim.errors import RemoteTaskError

    missing = tmp_path / "nowhere" / "models"
    specs = build_grid(estimator_specs(()), [1], [0])
    with pytest.raises(RemoteTaskError) as caught:
        run_benchmark(specs, tmp_path / "out", backend="ray", ray_address=cluster.address, models_dir=str(missing),
                      gripper="builtin", progress=False)
    message = str(caught.value)
    assert "\n" not in message and str(missing) in message and f"on node {LOOPBACK}" in message, message
    assert message.startswith("episode 'oracle|1|0' failed") and "ModelFolderError" in message
    assert _lines(tmp_path / "out") == []
    assert not ray.is_initialized()  # the pool let go of the cluster


def test_a_killed_driver_resumes_from_its_records(cluster, local_bench, tmp_path):
    out = tmp_path / "ray"
    argv = ["bench", "--out", str(out), *BENCH, "--backend", "ray", "--ray-address", cluster.address, "--no-progress"]
    proc = _start(argv, tmp_path / "killed")
    _wait_for_records(out, 3, proc)
    proc.kill()
    proc.wait(timeout=30)
    before = [ln for ln in _lines(out) if ln.endswith("}")]
    assert 3 <= len(before) < N_BENCH
    _, err = _run(argv, tmp_path / "resumed")
    after = _lines(out)
    assert after[: len(before)] == before  # kept as they were
    assert len(after) == N_BENCH == len({json.loads(ln)["key"] for ln in after})
    assert f"ray: {N_BENCH - len(before)} tasks ran on" in err  # only the missing episodes
    assert compare(local_bench, out) == []


def test_tolerance_study_on_two_nodes_gives_the_local_records(cluster, tmp_path):
    local, remote = tmp_path / "local", tmp_path / "ray"
    proc = _start(["bench", "--out", str(remote), *STUDY, "--backend", "ray", "--ray-address", cluster.address,
                   "--no-progress"], tmp_path / "study")
    try:  # the local run meanwhile, here: the two reports (most of the time) take a core each
        _local(["bench", "--out", str(local), *STUDY, "--workers", "1", "--no-progress"])
    except BaseException:
        proc.kill()
        raise
    _, err = _finish(proc, tmp_path / "study")
    assert len(_lines(local)) == 36  # the oracle lifted object 2: round 2 ran (7 families x 5 levels)
    assert err.count(" workers on ") == 2  # one pool per round
    assert compare(local, remote) == []


def test_t6d_generate_on_two_nodes_writes_the_local_files_and_resumes(cluster, tmp_path):
    local, remote = tmp_path / "local", tmp_path / "ray"
    _local(["generate", "--out", str(local), "--scenes", "3", *GENERATE])
    ray_args = ["--backend", "ray", "--ray-address", cluster.address, *GENERATE]
    _run(["generate", "--out", str(remote), "--scenes", "2", *ray_args], tmp_path / "first")
    stdout, err = _run(["generate", "--out", str(remote), "--scenes", "3", *ray_args], tmp_path / "resumed")
    assert "wrote 1 scenes (2 already complete)" in stdout and "ray: 1 tasks ran on" in err
    assert compare(local, remote) == []  # every file, the PNGs included, byte for byte
    assert len(list((remote / "train_synt").rglob("*.png"))) == len(list((local / "train_synt").rglob("*.png"))) > 0


def test_a_node_removed_mid_run_costs_nothing(cluster, local_bench, tmp_path):
    out = tmp_path / "ray"
    proc = _start(["bench", "--out", str(out), *BENCH, "--backend", "ray", "--ray-address", cluster.address,
                   "--no-progress"], tmp_path / "driver")
    try:
        _wait_for_records(out, 2, proc)
        other = next(n for n in cluster.list_all_nodes() if n is not cluster.head_node)  # the driver is on the head
        cluster.remove_node(other)
        _, err = _finish(proc, tmp_path / "driver")
    finally:
        if proc.poll() is None:
            proc.kill()
        if len(cluster.list_all_nodes()) < 2:  # the next tests get two nodes again
            cluster.add_node(num_cpus=1, node_ip_address=LOOPBACK)
            cluster.wait_for_nodes()
    assert "was lost" in err and "goes back to the queue" in err, err[-3000:]
    lines = _lines(out)
    assert len(lines) == N_BENCH == len({json.loads(ln)["key"] for ln in lines})  # complete, none twice
    assert compare(local_bench, out) == []
