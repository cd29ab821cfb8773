"""A private one-node Slurm cluster in a temporary folder, for tests and benchmarks.

Debian's ``slurm-wlm`` (slurmctld + slurmd, started directly, daemonised with pid files
in the folder; no systemd, nothing in /etc): its own ``slurm.conf`` with free ports,
``SlurmUser`` the current user, ``NodeAddr=127.0.0.1``, ``AuthType=auth/none`` with
``CredType=cred/none`` (no munge), ``batch_sched_delay=0``.  ``SLURM_CONF`` points the
client commands (sbatch, squeue, scontrol, scancel) at it.

    with PrivateCluster(folder) as cluster:   # raises ClusterUnavailable with the reason
        env = cluster.env                      # os.environ + SLURM_CONF
"""
from __future__ import annotations

import getpass
import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

SLURMCTLD = shutil.which("slurmctld") or "/usr/sbin/slurmctld"
SLURMD = shutil.which("slurmd") or "/usr/sbin/slurmd"


class ClusterUnavailable(RuntimeError):
    """Slurm cannot start here (the message says why)."""


def _free_ports(n: int) -> list:
    socks, ports = [], []
    for _ in range(n):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        socks.append(s)
        ports.append(s.getsockname()[1])
    for s in socks:
        s.close()
    return ports


class PrivateCluster:
    """One node (``lsnode``, all of this machine's CPUs) and one partition (``farm``)."""

    def __init__(self, folder: Path, cpus: int | None = None):
        self.folder = Path(folder)
        self.cpus = cpus or os.cpu_count() or 1
        self.conf = self.folder / "slurm.conf"
        self.env = dict(os.environ, SLURM_CONF=str(self.conf))

    def _write_conf(self) -> None:
        f = self.folder
        (f / "state").mkdir(parents=True, exist_ok=True)
        (f / "spool").mkdir(exist_ok=True)
        (f / "plugstack.conf").write_text("")
        ctld, slurmd = _free_ports(2)
        user = getpass.getuser()
        host = socket.gethostname()
        self.conf.write_text(f"""\
ClusterName=lstest
SlurmctldHost={host}(127.0.0.1)
SlurmUser={user}
SlurmdUser={user}
SlurmctldPort={ctld}
SlurmdPort={slurmd}
AuthType=auth/none
CredType=cred/none
StateSaveLocation={f}/state
SlurmdSpoolDir={f}/spool
SlurmctldPidFile={f}/slurmctld.pid
SlurmdPidFile={f}/slurmd.pid
SlurmctldLogFile={f}/slurmctld.log
SlurmdLogFile={f}/slurmd.log
PlugStackConfig={f}/plugstack.conf
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerParameters=batch_sched_delay=0
ReturnToService=2
MinJobAge=3600
KillWait=5
NodeName=lsnode NodeAddr=127.0.0.1 NodeHostname={host} CPUs={self.cpus} State=UNKNOWN
PartitionName=farm Nodes=lsnode Default=YES MaxTime=INFINITE State=UP
""")

    def start(self, timeout: float = 30.0) -> "PrivateCluster":
        """Start slurmctld and slurmd; wait until the node is idle."""
        for exe in (SLURMCTLD, SLURMD, shutil.which("sbatch")):
            if not exe or not os.path.exists(exe):
                raise ClusterUnavailable("Slurm is not installed (Debian: apt-get install slurm-wlm)")
        self._write_conf()
        for argv in ([SLURMCTLD, "-i", "-f", str(self.conf)],
                     [SLURMD, "-N", "lsnode", "-f", str(self.conf)]):
            proc = subprocess.run(argv, env=self.env, capture_output=True, text=True, timeout=60)
            if proc.returncode != 0:
                self.stop()
                raise ClusterUnavailable(f"{os.path.basename(argv[0])} did not start "
                                         f"(status {proc.returncode}): {proc.stderr.strip()[-400:]}"
                                         f"{self._log_tail()}")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            out = subprocess.run(["sinfo", "-h", "-o", "%t"], env=self.env, capture_output=True, text=True)
            if out.returncode == 0 and out.stdout.strip() in ("idle", "mix", "alloc"):
                return self
            time.sleep(0.3)
        self.stop()
        raise ClusterUnavailable(f"the Slurm node did not become idle in {timeout:.0f} s{self._log_tail()}")

    def _log_tail(self) -> str:
        tails = []
        for name in ("slurmctld.log", "slurmd.log"):
            p = self.folder / name
            if p.is_file():
                tails.append(f"\n{name}: " + " | ".join(p.read_text(errors="replace").splitlines()[-4:]))
        return "".join(tails)

    def stop(self) -> None:
        """Stop the daemons (their pids from the pid files) and wait for them to exit."""
        for name in ("slurmd.pid", "slurmctld.pid"):
            p = self.folder / name
            if not p.is_file():
                continue
            try:
                pid = int(p.read_text().strip())
                os.kill(pid, signal.SIGTERM)
            except (ValueError, ProcessLookupError, PermissionError):
                continue
            deadline = time.monotonic() + 15
            while time.monotonic() < deadline:
                try:
                    os.kill(pid, 0)
                except ProcessLookupError:
                    break
                time.sleep(0.1)
            else:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass

    def __enter__(self) -> "PrivateCluster":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
