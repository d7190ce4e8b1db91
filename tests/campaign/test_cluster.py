"""A real external cluster: `dask scheduler` and two `dask worker` processes started here
on 127.0.0.1; the campaign runs through --scheduler and gives what the embedded one does."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from mintraj.ports import free_tcp_port
from tests.campaign.conftest import campaign_file, hop, rows, run_mintraj
from tests.conftest import SUBPROCESS_ENV

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=13)]

SAME_M = 1e-3


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[str]:
    port = free_tcp_port()
    address = f"tcp://127.0.0.1:{port}"
    dask = [sys.executable, "-m", "dask"]
    procs = [subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], env=SUBPROCESS_ENV, cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen(
                [*dask, "worker", address, "--nthreads", "1", "--no-dashboard"],
                env=SUBPROCESS_ENV, cwd=tmp_path, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL))
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)


@pytest.mark.timeout(900)
def test_an_external_cluster_flies_the_campaign_as_the_embedded_one_does(
        tmp_path: Path, cluster: str) -> None:
    path = campaign_file(tmp_path, plans=hop("hop", "[[6.0, 0.0, 0.0]]"), seeds=1)
    external, embedded = tmp_path / "external", tmp_path / "embedded"
    done = run_mintraj("campaign", str(path), "--out", str(external), "--scheduler", cluster)
    assert done.returncode == 0, done.stderr[-3000:]
    assert f"scheduler {cluster}" in done.stderr
    alone = run_mintraj("campaign", str(path), "--out", str(embedded), "--workers", "1")
    assert alone.returncode == 0, alone.stderr[-3000:]
    ext = {r["run_id"]: r for r in rows(external)}
    emb = {r["run_id"]: r for r in rows(embedded)}
    assert set(ext) == set(emb) and len(ext) == 1
    assert all(r["status"] == "ok" for r in ext.values())
    assert {r["worker"] for r in ext.values()} != {r["worker"] for r in emb.values()}
    for run_id, r in ext.items():
        for key in ("rms_error_m", "max_error_m", "tf_s"):
            assert abs(r[key] - emb[run_id][key]) <= SAME_M, (key, r[key], emb[run_id][key])
