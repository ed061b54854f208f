"""survive compare on Ray: a local instance reachable from this machine only, and a cluster of two nodes.

Every Ray started here is on 127.0.0.1. Ray swaps 127.0.0.1 for the machine's network address while its
multi-node clusters are on (``ray._private.services.resolve_ip_for_localhost``), so the local instance of
``--backend ray`` turns them off (survive.compare.runner), and the two-node cluster, which needs them
on, runs in network and process namespaces of its own (``unshare``), where 127.0.0.1 is the only address
there is and ``ray stop`` sees only its own processes.
"""

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from survive.cli import main
from tests.helpers import TINY

ROOT = Path(__file__).resolve().parents[1]
LOOPBACK = {"127.0.0.1", "::ffff:127.0.0.1"}


def compare_command(tiny, *extra):
    """A tiny comparison of Survive and PPO on one seed: two runs, one for each node."""
    return ["compare", "--algos", "survive,ppo", "--seeds", "1", "--budget", "300", "--eval-every", "100"] + [
        "--eval-episodes", "2", "--survive-config", str(tiny), "--no-progress", "--no-report", *extra,
    ]  # fmt: skip


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(TINY))
    return path


def listening_addresses(pids):
    """The local addresses that the processes ``pids`` listen on (TCP)."""
    import psutil

    return {c.laddr.ip for c in psutil.net_connections(kind="tcp") if c.status == "LISTEN" and c.pid in pids}


@pytest.mark.compare
def test_a_local_ray_has_its_node_and_every_server_on_127_0_0_1(tmp_path, tiny, monkeypatch, capsys):
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'survive[ray]')")
    psutil = pytest.importorskip("psutil")
    seen = {}
    real_get = ray.get

    def get(*args, **kwargs):  # a run has finished: Ray's servers and workers are all up
        if not seen:
            seen["node"] = ray.util.get_node_ip_address()
            seen["addresses"] = listening_addresses({p.pid for p in psutil.Process().children(recursive=True)})
        return real_get(*args, **kwargs)

    monkeypatch.setattr(ray, "get", get)
    flag = os.environ.get("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER")
    out = tmp_path / "compare"
    assert main(compare_command(tiny, "--backend", "ray", "--workers", "2", "--out", str(out))) == 0
    assert seen["node"] == "127.0.0.1"
    assert seen["addresses"]
    assert seen["addresses"] <= LOOPBACK, seen["addresses"]
    assert "Ray ran the 2 runs on 1 node" in capsys.readouterr().err
    assert {p.stem for p in (out / "runs").glob("*.json")} == {"survive__seed0", "ppo__seed0"}
    assert os.environ.get("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER") == flag  # put back as it was


def _unshare_works():
    if sys.platform != "linux" or shutil.which("unshare") is None:
        return False
    command = ["unshare", "--net", "--pid", "--fork", "--kill-child", "--mount-proc", "true"]
    return subprocess.run(command, capture_output=True, timeout=30).returncode == 0


CLUSTER = """
set -u
ip link set lo up
RAY="$PYTHON -m ray.scripts.scripts"
TMP=$(mktemp -d /tmp/survive-ray.XXXXXX)  # short: Ray's socket paths must fit in 107 characters
trap '$RAY stop --force >/dev/null 2>&1; rm -rf "$TMP"' EXIT
NODE="--node-ip-address=127.0.0.1 --num-cpus=1 --object-store-memory=100000000 --disable-usage-stats"
timeout 120 $RAY start --head --port=6380 --include-dashboard=false --temp-dir="$TMP" $NODE >"$OUT/head.log" 2>&1 \\
    || { echo "ray start --head failed"; cat "$OUT/head.log"; exit 3; }
timeout 120 $RAY start --address=127.0.0.1:6380 $NODE >"$OUT/worker.log" 2>&1 \\
    || { echo "ray start (worker) failed"; cat "$OUT/worker.log"; exit 4; }
ip -brief address >"$OUT/interfaces.txt"
ss -ltnH | awk '{print $4}' >"$OUT/listening.txt"
timeout 300 $PYTHON -m survive.cli $COMPARE --backend ray --ray-address 127.0.0.1:6380 --workers 2 \\
    --out "$OUT/ray" 2>"$OUT/ray.err"
echo "ray: $?"
timeout 60 $RAY stop --force >/dev/null 2>&1
timeout 300 $PYTHON -m survive.cli $COMPARE --backend local --workers 2 --out "$OUT/local" 2>"$OUT/local.err"
echo "local: $?"
"""

UNEQUAL = ("wall_s", "host", "train_s", "traceback", "agent_dir")
"""What two runs of the same task may differ in: the time they took, and where."""


def same_results(folder):
    """Every run of a results folder, with what differs from machine to machine taken out."""

    def strip(value):
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items() if k not in UNEQUAL}
        return [strip(v) for v in value] if isinstance(value, list) else value

    return {path.stem: strip(json.loads(path.read_text())) for path in sorted((folder / "runs").glob("*.json"))}


@pytest.mark.slow
@pytest.mark.compare
@pytest.mark.skipif(not _unshare_works(), reason="needs unshare (network and pid namespaces): Ray on 127.0.0.1 only")
def test_a_two_node_ray_cluster_on_127_0_0_1_runs_on_both_nodes_what_the_local_pool_runs(tmp_path, tiny):
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'survive[ray]')")
    compare = " ".join(compare_command(tiny))
    env = {**os.environ, "PYTHON": sys.executable, "OUT": str(tmp_path), "COMPARE": compare}
    paths = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))  # Ray's workers import this survive
    env.update(RAY_USAGE_STATS_ENABLED="0", PYTHONPATH=paths)
    command = ["unshare", "--net", "--pid", "--fork", "--kill-child", "--mount-proc", "bash", "-c", CLUSTER]
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=900)
    report = textwrap.indent(done.stdout + done.stderr, "  ")
    assert "ray: 0" in done.stdout, report + (tmp_path / "ray.err").read_text()
    assert "local: 0" in done.stdout, report + (tmp_path / "ray.err").read_text()
    # the namespace had no address but 127.0.0.1, and the head, the worker and their servers listened there
    assert (tmp_path / "interfaces.txt").read_text().split()[0] == "lo"
    listening = {line.rsplit(":", 1)[0].strip("[]") for line in (tmp_path / "listening.txt").read_text().split()}
    assert listening == {"127.0.0.1"} or listening <= LOOPBACK, listening
    assert "Ray ran the 2 runs on 2 nodes" in (tmp_path / "ray.err").read_text()
    ray_runs, local_runs = same_results(tmp_path / "ray"), same_results(tmp_path / "local")
    assert set(ray_runs) == {"survive__seed0", "ppo__seed0"}
    assert ray_runs == local_runs
