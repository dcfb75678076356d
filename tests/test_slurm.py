"""Sweeps on a real Slurm: Debian's slurmctld, slurmd and munge on this machine, one node,
accounting off (scripts/slurm-up.sh), driven by `heapfoam sweep --profile` through the
packaged profile (pipeline/sweeps/slurm-profile) and the Snakemake Slurm executor plugin.

Two potential points and one that fails at run time, then one CFD point on 2 ranks: each
point is a Slurm job (its id in status.json, its allocation in slurmctld's log), the CFD job
asks Slurm for 2 tasks and pimpleFoam runs on both, the points are collected into sweep.nc,
and the failed point makes the sweep exit 1. Skipped without Slurm (or without root to start
it), except in CI, where a missing Slurm is a failure.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest

from pipeline import archive
from pipeline.sweep.collect import sweep_folder
from pipeline.sweep.point import read_status
from tests.conftest import IN_CI, heapfoam, require_openfoam

REPO = Path(__file__).resolve().parents[1]
PROFILE = REPO / "pipeline" / "sweeps" / "slurm-profile" / "config.yaml"
PARTITION = "local"  # scripts/slurm-up.sh's
CTLD_LOG = Path("/var/log/slurm/slurmctld.log")  # scripts/slurm-up.sh's


@dataclass(frozen=True)
class Cluster:
    partition: str
    log_start: int  # slurmctld's log before this module's jobs (job ids restart at a clean start)

    def log(self) -> str:
        """What slurmctld logged since the module began."""
        with CTLD_LOG.open("rb") as log:
            log.seek(self.log_start)
            return log.read().decode(errors="replace")


@pytest.fixture(scope="module")
def slurm() -> Cluster:
    """A running one-node Slurm: started (or found idle) by scripts/slurm-up.sh."""
    if not IN_CI:
        if shutil.which("slurmctld") is None:
            pytest.skip("Slurm is not installed (scripts/slurm-up.sh installs it as root)")
        if os.geteuid() != 0:
            pytest.skip("starting Slurm needs root (scripts/slurm-up.sh)")
    up = subprocess.run(
        ["bash", str(REPO / "scripts" / "slurm-up.sh")], capture_output=True, text=True, timeout=900
    )
    assert up.returncode == 0, up.stdout + up.stderr
    return Cluster(PARTITION, CTLD_LOG.stat().st_size)


def cluster_profile(folder: Path, partition: str) -> Path:
    """The packaged profile as the README tells a cluster user to edit it: this cluster's
    partition, and no account (a Slurm without accounting has none to charge). The plugin's
    first status check comes 2 s after a submission, not 40: a one-node cluster with nothing
    else queued answers at once (still well under MinJobAge / 3, scripts/slurm-up.sh)."""
    text = PROFILE.read_text()
    assert 'slurm_partition: "compute"' in text and 'slurm_account: "myproject"' in text
    text = text.replace('slurm_partition: "compute"', f'slurm_partition: "{partition}"')
    text = "\n".join(line for line in text.splitlines() if "slurm_account:" not in line)
    text += "\nslurm-init-seconds-before-status-checks: 2"
    folder.mkdir()
    (folder / "config.yaml").write_text(text + "\n")
    return folder


def write_spec(path: Path, name: str, tiers: str, axes: str, extra: str = "") -> Path:
    path.write_text(
        f'name = "{name}"\nbase = "square-15hz"\ntiers = {tiers}\n{extra}\n'
        f'[set]\n"heap.cells" = 50\n"mesh.max_periods" = 2\n"mesh.steps_per_period" = 24\n'
        f"[axes]\n{axes}\n"
    )
    return path


def seen_by_slurm(cluster: Cluster, job_id: str) -> None:
    """slurmctld's log saw the job submitted and done."""
    log = cluster.log()
    for said in ("_slurm_rpc_submit_batch_job: JobId={} ", "_job_complete: JobId={} done"):
        assert said.format(job_id) in log, f"{said.format(job_id)!r} is not in {CTLD_LOG}"


def job_record(job_id: str) -> str:
    """`scontrol show job`: a finished job is kept MinJobAge = 300 s (scripts/slurm-up.sh)."""
    shown = subprocess.run(["scontrol", "show", "job", job_id], capture_output=True, text=True)
    assert shown.returncode == 0, shown.stderr
    return shown.stdout


def test_potential_points_run_as_slurm_jobs_and_a_failed_one_exits_1(slurm, tmp_path):
    profile = cluster_profile(tmp_path / "profile", slurm.partition)
    # t~ = 100 passes the scene's checks but the heap would reach the plate: fails when run
    spec = write_spec(
        tmp_path / "pot.toml", "slurm-pot", '["potential"]', '"heap.t_end" = [0.04, 0.05, 100.0]'
    )
    done = heapfoam("sweep", str(spec), "--runs", str(tmp_path / "runs"), "--profile", str(profile))
    assert done.returncode == 1, done.stdout + done.stderr
    assert "3 points run, 1 of 3 failed" in done.stdout, done.stdout
    folder = sweep_folder(tmp_path / "runs", "slurm-pot")
    names = ["heap_t_end-0.04", "heap_t_end-0.05", "heap_t_end-100.0"]
    statuses = [read_status(folder, name) for name in names]
    assert [s["status"] for s in statuses] == ["ok", "ok", "failed"]
    for status in statuses:
        assert status["slurm_job_id"], status  # the point ran inside a Slurm job
        seen_by_slurm(slurm, status["slurm_job_id"])
    ds = archive.read(folder / "sweep.nc")
    assert ds["status"].values.tolist() == [0, 0, 1]


def test_a_cfd_point_runs_on_the_tasks_its_job_asked_for(slurm, tmp_path):
    require_openfoam()
    profile = cluster_profile(tmp_path / "profile", slurm.partition)
    spec = write_spec(
        tmp_path / "cfd.toml", "slurm-cfd", '["foam"]', '"forcing.frequency" = [15.0]', "ranks = 2"
    )
    done = heapfoam("sweep", str(spec), "--runs", str(tmp_path / "runs"), "--profile", str(profile))
    folder = sweep_folder(tmp_path / "runs", "slurm-cfd")
    status = read_status(folder, "forcing_frequency-15.0")
    assert done.returncode == 0, done.stdout + done.stderr + str(status)
    assert status["status"] == "ok" and status["slurm_job_id"], status
    seen_by_slurm(slurm, status["slurm_job_id"])
    job = job_record(status["slurm_job_id"])
    assert "NumTasks=2 " in job and "CPUs/Task=1 " in job, job  # the tasks of its 2 ranks
    (log,) = (folder / "points" / "forcing_frequency-15.0").rglob("log.pimpleFoam")
    ranks = set(re.findall(r"^nProcs : (\d+)$", log.read_text(), re.MULTILINE))
    assert ranks == {"2"}, ranks  # every chunk of the run on the job's 2 tasks
    job_log = (folder / "points" / "forcing_frequency-15.0" / "job.log").read_text()
    for k in (1, 2):  # the batch job's log shows the CFD's progress, a line a period
        assert f"pimpleFoam square-15hz: period {k} of at most 2, " in job_log, job_log
    ds = archive.read(folder / "sweep.nc")
    assert ds["status"].values.tolist() == [0]
