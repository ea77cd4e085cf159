"""The executor on Ray: a killed run resumes with no cell lost or recorded twice; failed cells are
retried, recorded with their error, and do not stop the suite; a suite survives losing a node of
a cluster (simulated on the loopback address)."""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

SUITE = """
name = "executor-test"
title = "cells that sleep, and cells that fail"
kind = "noop"
retries = {retries}

[grid]
learner = {learners}
seed = [0, 1, 2, 3, 4, 5]

[settings.ok]
sleep = {sleep}

[settings.bad]
fail = true
"""
# without the suite's own thread cap (conftest): a driver run with it caps its cells too
ENV = {k: v for k, v in os.environ.items() if k != "APPRENTICE_THREADS"}
ENV |= {"APPRENTICE_QUIET": "1", "RAY_USAGE_STATS_ENABLED": "0"}


def suite(tmp_path: Path, learners: list[str], sleep: float, retries: int = 1) -> Path:
    path = tmp_path / "suite.toml"
    path.write_text(SUITE.format(learners=json.dumps(learners), sleep=sleep, retries=retries))
    return path


def bench(*args: str | Path) -> list[str]:
    return [sys.executable, "-m", "apprentice", "bench", *map(str, args), "--no-report"]


def lines(out: Path) -> list[dict]:
    path = out / "records.jsonl"
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.endswith("}")]


def wait_for_records(out: Path, n: int, proc: subprocess.Popen, timeout: float = 90.0) -> None:
    deadline = time.monotonic() + timeout
    while len(lines(out)) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no records appeared"
        time.sleep(0.05)


def test_a_killed_run_resumes_and_failed_cells_are_recorded(tmp_path: Path) -> None:
    path, out = suite(tmp_path, ["ok", "bad"], 0.25), tmp_path / "out"
    proc = subprocess.Popen(
        bench(path, "--out", out, "--workers", "1"),
        env=ENV,
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_for_records(out, 3, proc)
    finally:
        with contextlib.suppress(ProcessLookupError):  # the driver and the local Ray it started
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    before = (out / "records.jsonl").read_bytes()
    kept = lines(out)
    assert 3 <= len(kept) < 12
    assert len({r["key"] for r in kept}) == len(kept)

    done = subprocess.run(
        bench(path, "--out", out, "--workers", "1"),
        env=ENV,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 1, done.stderr  # failed cells: a non-zero exit, after the suite
    assert "Traceback" not in done.stderr
    after = (out / "records.jsonl").read_bytes()
    whole = before[: before.rfind(b"\n") + 1]  # what the killed run had written completely
    assert after.startswith(whole)  # nothing written before is lost or changed
    records = lines(out)
    ok = [r for r in records if r["status"] == "ok"]
    assert sorted(r["cell"]["seed"] for r in ok) == list(range(6))  # each ok cell exactly once
    assert all(r["cell"]["learner"] == "ok" for r in ok)
    failed = {r["key"]: r for r in records if r["status"] == "failed"}
    assert len(failed) == 6
    assert all("fails on purpose" in r["error"] for r in failed.values())
    cores = len(os.sched_getaffinity(0))
    for r in ok:
        assert r["wall_s"] >= 0.25 and r["versions"]["apprentice"] and r["host"]
        assert r["threads"] == cores  # --workers 1: a cell's learner may take every core
    summary = done.stdout.strip().splitlines()[-1]
    assert "(6 failed)" in summary and "already in" in summary


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _processes() -> dict[int, tuple[int, str]]:
    """Every process: pid -> (parent pid, command line)."""
    out = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            parent = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        out[int(entry.name)] = (parent, cmd)
    return out


def _cluster_pids(port: int) -> dict[int, str]:
    """Processes of the cluster whose head listens on ``port``, and their children (the agents
    and workers a raylet starts rename themselves): pid -> command line."""
    marks = (f"127.0.0.1:{port}", f"gcs_server_port={port}")
    procs = _processes()
    out = {pid: cmd for pid, (_, cmd) in procs.items() if any(m in cmd for m in marks)}
    grew = True
    while grew:
        children = {pid: cmd for pid, (parent, cmd) in procs.items() if parent in out}
        grew = bool(set(children) - set(out))
        out.update(children)
    return out


LOOPBACK = {
    **ENV,
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
    "RAY_AUTH_TOKEN": secrets.token_hex(16),
}
"""Ray replaces 127.0.0.1 by the machine's address (its cluster mode); this setting, its own,
keeps the head and the driver on the loopback address. The token is the cluster's own: Ray 2.61
refuses ``ray start`` without one (Rays without token authentication ignore it)."""
CLUSTER_ENV = {
    **LOOPBACK,
    # notice a dead node within about two seconds (Ray's defaults take about half a minute)
    "RAY_health_check_initial_delay_ms": "0",
    "RAY_health_check_period_ms": "500",
    "RAY_health_check_timeout_ms": "500",
    "RAY_health_check_failure_threshold": "3",
}
SECOND_NODE = """
import sys
import ray._private.services as services
services.resolve_ip_for_localhost = lambda host: host  # stay on 127.0.0.1, as asked
from ray.scripts.scripts import main
sys.argv = ["ray", *sys.argv[1:]]
main()
"""
"""``ray start`` for a node joining a cluster on 127.0.0.1: Ray's cluster mode (which the
loopback setting above turns off, and with it joining) would rewrite 127.0.0.1 to the machine's
own address, and a second node may listen on the loopback address only."""


def _ray(*args: str, second: bool = False) -> None:
    if second:
        cmd = [sys.executable, "-c", SECOND_NODE, *args]
        env = {k: v for k, v in CLUSTER_ENV.items() if k != "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"}
    else:
        beside = Path(sys.executable).with_name("ray")  # the venv's, else the one on PATH
        ray = str(beside) if beside.is_file() else shutil.which("ray")
        assert ray, "the ray command is not installed: pip install -e '.[test]'"
        cmd, env = [ray, *args], CLUSTER_ENV
    subprocess.run(cmd, env=env, check=True, capture_output=True, timeout=120)


def test_a_suite_on_a_cluster_survives_losing_a_node(tmp_path: Path) -> None:
    port = _free_port()
    started: set[int] = set()
    try:
        _ray(
            "start",
            "--head",
            "--port",
            str(port),
            "--num-cpus",
            "1",
            "--include-dashboard",
            "false",
            "--disable-usage-stats",
        )
        head = set(_cluster_pids(port))
        started |= head
        _ray(
            "start",
            "--address",
            f"127.0.0.1:{port}",
            "--node-ip-address",
            "127.0.0.1",
            "--num-cpus",
            "1",
            "--disable-usage-stats",
            second=True,
        )
        second = _cluster_pids(port)
        started |= set(second)
        raylets = [p for p, cmd in second.items() if p not in head and "/raylet " in cmd]
        assert len(raylets) == 1, second

        path, out = suite(tmp_path, ["ok"], 0.6, retries=3), tmp_path / "out"
        address = f"127.0.0.1:{port}"
        proc = subprocess.Popen(
            bench(path, "--out", out, "--address", address),
            env=LOOPBACK,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 90
        while len({r["node"] for r in lines(out)}) < 2:  # both nodes have run a cell
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the second node ran no cell"
            time.sleep(0.05)
        os.kill(raylets[0], signal.SIGKILL)  # the second node goes, mid-suite
        assert len(lines(out)) < 6
        _, stderr = proc.communicate(timeout=180)
        assert proc.returncode == 0, stderr
        records = lines(out)
        assert sorted(r["cell"]["seed"] for r in records) == list(range(6))  # each exactly once
        assert all(r["status"] == "ok" for r in records)
        assert len({r["node"] for r in records}) == 2  # both nodes ran cells
        again = subprocess.run(
            bench(path, "--out", out, "--address", address),
            env=LOOPBACK,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert again.returncode == 0, again.stderr
        assert "0 cells ran" in again.stdout and lines(out) == records  # nothing computed
    finally:
        started |= set(_cluster_pids(port))  # the workers the nodes started since
        for pid in started:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
