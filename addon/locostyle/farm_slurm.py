"""Slurm for a farm plan (no ``bpy``): sbatch scripts per stage, a dependency chain
(``--dependency=afterok``), progress from ``scontrol``/``squeue``, resubmission of what
failed and ``scancel`` on cancel.

Each array stage's task index is the plan's index (chunk or style), so resubmitting
chunks 1 and 3 is ``sbatch --array=1,3`` of the same script.  What is done is read from
the disk (frames whole, result files present), never trusted to the scheduler alone:
Slurm forgets finished jobs after ``MinJobAge``.  The submissions are kept in
``WORK/slurm.json``.
"""
from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import time
from typing import Dict, List, Optional, Sequence, Tuple

from . import farm, farm_frames, farm_train

STATE_FILE = "slurm.json"
ACTIVE = {"PENDING", "RUNNING", "CONFIGURING", "COMPLETING", "SUSPENDED", "REQUEUED", "RESIZING",
          "REQUEUE_HOLD", "REQUEUE_FED", "SIGNALING", "STAGE_OUT"}
BLOCKED_REASONS = {"DependencyNeverSatisfied"}


class SlurmError(farm.FarmError):
    """A Slurm command failed (the message holds the command and what it printed)."""


def _slurm(argv: Sequence[str], check: bool = True) -> subprocess.CompletedProcess:
    try:
        proc = subprocess.run(list(argv), capture_output=True, text=True, timeout=60)
    except FileNotFoundError:
        raise SlurmError(f"'{argv[0]}' was not found: install Slurm's client commands "
                         f"(Debian: slurm-client or slurm-wlm)") from None
    if check and proc.returncode != 0:
        raise SlurmError(f"{' '.join(argv)} failed (status {proc.returncode}): "
                         f"{(proc.stderr or proc.stdout).strip()}")
    return proc


# ---- state -----------------------------------------------------------------------------

def state_path(plan: dict) -> str:
    return os.path.join(plan["work_dir"], STATE_FILE)


def load_state(plan: dict) -> dict:
    """The submissions made so far (empty when none)."""
    path = state_path(plan)
    if not os.path.isfile(path):
        return {"submissions": [], "options": {}}
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def save_state(plan: dict, state: dict) -> None:
    farm.write_json(state_path(plan), state)


# ---- scripts ---------------------------------------------------------------------------

def _header(plan: dict, stage: str, array: bool, cpus: int) -> List[str]:
    logs = os.path.join(plan["work_dir"], "logs")
    name = os.path.basename(plan["work_dir"].rstrip("/")) or "farm"
    out = os.path.join(logs, f"{stage}_%A_%a.log" if array else f"{stage}_%j.log")
    lines = ["#!/bin/bash", f"#SBATCH --job-name=ls-{stage}-{name}", f"#SBATCH --output={out}",
             f"#SBATCH --cpus-per-task={cpus}", "set -euo pipefail",
             "trap times EXIT   # the CPU time of the task and its children, at the end of the log"]
    for key, value in farm.task_env(plan).items():
        lines.append(f"export {key}={shlex.quote(value)}")
    lines.append(f"cd {shlex.quote(plan['work_dir'])}")
    return lines


def _case(commands: Sequence[str]) -> List[str]:
    lines = ['case "$SLURM_ARRAY_TASK_ID" in']
    for k, cmd in enumerate(commands):
        lines.append(f"  {k}) {cmd} ;;")
    lines += ['  *) echo "no task $SLURM_ARRAY_TASK_ID in this plan" >&2; exit 2 ;;', "esac"]
    return lines


def write_scripts(plan: dict, cpus_per_task: int = 1) -> Dict[str, str]:
    """Write one sbatch script per stage into WORK/slurm/; returns stage -> path."""
    folder = os.path.join(plan["work_dir"], "slurm")
    os.makedirs(folder, exist_ok=True)
    os.makedirs(os.path.join(plan["work_dir"], "logs"), exist_ok=True)
    work = plan["work_dir"]

    def lc(*a: str) -> str:
        return farm.shell_line(farm.locostyle_command(plan, *a))

    bodies: Dict[str, Tuple[bool, List[str]]] = {}
    if plan.get("training"):
        n = len(plan["training"]["tasks"])
        bodies["train"] = (True, _case([lc("farm", "task", work, "train", str(k)) for k in range(n)]))
        bodies["merge"] = (False, [lc("farm", "merge", work)])
    if plan.get("shot"):
        bodies["bake"] = (False, [farm.shell_line(farm.bake_command(plan))])
        renders = [farm.shell_line(farm.render_command(plan, k, threads=cpus_per_task))
                   + " && " + lc("farm", "verify", work, "--chunk", str(k))
                   for k in range(len(plan["shot"]["chunks"]))]
        bodies["render"] = (True, _case(renders))
        bodies["check"] = (False, [lc("farm", "check", work)])
    paths = {}
    for stage, (array, body) in bodies.items():
        path = os.path.join(folder, f"{stage}.sbatch")
        text = "\n".join(_header(plan, stage, array, cpus_per_task if stage == "render" else 1) + body) + "\n"
        tmp = f"{path}.tmp"
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp, 0o755)
        os.replace(tmp, path)
        paths[stage] = path
    return paths


# ---- what is done ----------------------------------------------------------------------

def todo(plan: dict, stage: str) -> List[int]:
    """Task indices of ``stage`` whose results are not (all) on disk."""
    if stage == "train":
        return farm_train.pending_styles(plan)
    if stage == "merge":
        return [] if farm_train.merged(plan) else [0]
    if stage == "bake":
        return [] if farm.read_summary(plan) else [0]
    if stage == "render":
        return farm_frames.incomplete_chunks(plan)
    if stage == "check":
        return [] if farm_frames.check_done(plan) else [0]
    raise farm.FarmError(f"unknown stage '{stage}' (expected one of {', '.join(farm.STAGES)})")


# ---- submission ------------------------------------------------------------------------

def _indices_text(indices: Sequence[int]) -> str:
    return ",".join(str(i) for i in indices)


def submit(plan: dict, partition: Optional[str] = None, sbatch_options: str = "",
           cpus_per_task: int = 1, force: bool = False) -> List[dict]:
    """Submit every stage with work left, each depending (afterok) on the stage before
    it when that one is submitted too; a stage after a resubmitted one is redone whole.
    Returns the submissions made (stage, job_id, indices)."""
    if cpus_per_task < 1:
        raise farm.FarmError(f"--cpus-per-task must be >= 1, got {cpus_per_task}")
    try:
        extra = shlex.split(sbatch_options or "")
    except ValueError as exc:
        raise farm.FarmError(f"--sbatch-options: {exc} in '{sbatch_options}'") from None
    if plan.get("shot") and not plan["shot"]["chunks"]:
        raise farm.FarmError("the plan has no frame range yet: make it with --frames A-B or --bake")
    state = load_state(plan)
    if not force:
        active = active_jobs(plan, state)
        if active:
            raise farm.FarmError(f"jobs of this plan are still queued or running ({', '.join(active)}): "
                                 f"wait for them ('farm status --wait'), or 'farm cancel' first")
    scripts = write_scripts(plan, cpus_per_task)
    made: List[dict] = []
    previous: Optional[str] = None
    redo = False
    for stage in farm.stages(plan):
        left = list(range(farm.stage_size(plan, stage))) if redo else todo(plan, stage)
        if not left:
            previous = None
            continue
        argv = ["sbatch", "--parsable"]
        if partition:
            argv.append(f"--partition={partition}")
        argv += extra
        if stage in ("train", "render"):
            argv.append(f"--array={_indices_text(left)}")
        if previous:
            argv.append(f"--dependency=afterok:{previous}")
        argv.append(scripts[stage])
        job_id = _slurm(argv).stdout.strip().split(";")[0]
        if not re.fullmatch(r"\d+", job_id):
            raise SlurmError(f"sbatch printed '{job_id}', expected a job id")
        sub = {"stage": stage, "job_id": job_id, "indices": left, "time": time.time(),
               "command": argv}
        state["submissions"].append(sub)
        made.append(sub)
        save_state(plan, state)
        previous, redo = job_id, True
    state["options"] = {"partition": partition, "sbatch_options": sbatch_options,
                        "cpus_per_task": cpus_per_task}
    state["cancelled"] = False
    save_state(plan, state)
    return made


# ---- progress --------------------------------------------------------------------------

def _expand(text: str) -> List[int]:
    out: List[int] = []
    for part in text.split("%")[0].split(","):
        part = part.strip()
        if not part:
            continue
        a, _, b = part.partition("-")
        b = b.split(":")[0]
        out += list(range(int(a), int(b or a) + 1))
    return out


def job_tasks(job_id: str) -> Dict[Optional[int], Dict[str, str]]:
    """Slurm's view of one job (``scontrol show job -o``): task index (None for a job
    that is not an array) -> {state, reason, exit}; empty when Slurm no longer knows it."""
    proc = _slurm(["scontrol", "show", "job", "-o", str(job_id)], check=False)
    out: Dict[Optional[int], Dict[str, str]] = {}
    if proc.returncode != 0:
        return out
    for line in proc.stdout.splitlines():
        fields = dict(tok.split("=", 1) for tok in line.split() if "=" in tok)
        info = {"state": fields.get("JobState", "UNKNOWN"), "reason": fields.get("Reason", ""),
                "exit": fields.get("ExitCode", ""), "job": fields.get("JobId", "")}
        if "ArrayTaskId" in fields and fields.get("ArrayJobId") == str(job_id):
            for k in _expand(fields["ArrayTaskId"]):
                out[k] = info
        elif fields.get("JobId") == str(job_id):
            out[None] = info
    return out


def _latest(state: dict) -> Dict[Tuple[str, int], dict]:
    """(stage, index) -> the last submission that ran it."""
    out: Dict[Tuple[str, int], dict] = {}
    for sub in state["submissions"]:
        for k in sub["indices"]:
            out[(sub["stage"], k)] = sub
    return out


def status(plan: dict, state: Optional[dict] = None) -> dict:
    """Where the plan stands: per stage and task, what is on disk (done) and Slurm's
    state of the task's last submission; overall ``state``: done, running, failed
    (nothing queued or running, work left: resubmit), not submitted or cancelled."""
    state = load_state(plan) if state is None else state
    latest = _latest(state)
    cache: Dict[str, Dict] = {}
    stages_out = {}
    any_active = False
    all_done = True
    for stage in farm.stages(plan):
        left = set(todo(plan, stage))
        tasks = []
        for k in range(farm.stage_size(plan, stage)):
            sub = latest.get((stage, k))
            info = {"state": "NOT SUBMITTED", "reason": "", "exit": ""}
            if sub:
                jobs = cache.setdefault(sub["job_id"], job_tasks(sub["job_id"]))
                info = dict(jobs.get(k if stage in ("train", "render") else None)
                            or {"state": "GONE", "reason": "no longer known to Slurm", "exit": ""})
                info["job_id"] = sub["job_id"]
            blocked = info["state"] == "PENDING" and info["reason"] in BLOCKED_REASONS
            active = info["state"] in ACTIVE and not blocked
            any_active |= active
            tasks.append({"index": k, "done": k not in left, "active": active, "blocked": blocked, **info})
        all_done &= not left
        stages_out[stage] = {"tasks": tasks, "done": sum(t["done"] for t in tasks), "total": len(tasks)}
    if plan.get("shot") and plan["shot"]["chunks"]:
        rep = farm_frames.verify(plan)
        frames = {"whole": len(rep["ok"]), "total": rep["frames"]}
    else:
        frames = None
    if all_done:
        overall = "done"
    elif any_active:
        overall = "running"
    elif state.get("cancelled"):
        overall = "cancelled"
    elif not state["submissions"]:
        overall = "not submitted"
    else:
        overall = "failed"
    return {"state": overall, "stages": stages_out, "frames": frames}


def active_jobs(plan: dict, state: Optional[dict] = None) -> List[str]:
    """Job ids (``ID`` or ``ID_INDEX``) of the plan that are queued (not blocked) or running."""
    st = status(plan, state)
    out = []
    for stage, s in st["stages"].items():
        for t in s["tasks"]:
            if t["active"]:
                out.append(t["job_id"] + (f"_{t['index']}" if stage in ("train", "render") else ""))
    return out


def wait(plan: dict, timeout: float = 3600.0, poll: float = 1.0) -> dict:
    """Poll ``status`` until nothing of the plan is queued or running (done, failed or
    blocked), or ``timeout`` seconds; returns the last status."""
    deadline = time.monotonic() + timeout
    while True:
        st = status(plan)
        active = any(t["active"] for s in st["stages"].values() for t in s["tasks"])
        if not active or time.monotonic() > deadline:
            st["timed_out"] = active
            return st
        time.sleep(poll)


def resubmit(plan: dict, partition: Optional[str] = None, sbatch_options: Optional[str] = None,
             cpus_per_task: Optional[int] = None) -> List[dict]:
    """Resubmit what failed: refuses while jobs are queued or running; cancels the jobs
    blocked behind a failure (DependencyNeverSatisfied), then submits the stages with work
    left (failed chunks and styles only; later stages whole).  The options default to
    those of the last submission."""
    state = load_state(plan)
    if not state["submissions"]:
        raise farm.FarmError(f"nothing was submitted for '{plan['work_dir']}' yet: use 'farm slurm'")
    active = active_jobs(plan, state)
    if active:
        raise farm.FarmError(f"jobs are still queued or running ({', '.join(active)}): wait for them "
                             f"('farm status --wait') before resubmitting")
    st = status(plan, state)
    blocked = sorted({t["job_id"] for s in st["stages"].values() for t in s["tasks"] if t["blocked"]})
    if blocked:
        _slurm(["scancel", *blocked], check=False)
    opts = state.get("options", {})
    return submit(plan, partition if partition is not None else opts.get("partition"),
                  sbatch_options if sbatch_options is not None else opts.get("sbatch_options", ""),
                  cpus_per_task or opts.get("cpus_per_task", 1), force=True)


def cancel(plan: dict) -> List[str]:
    """``scancel`` every job of the plan still known to Slurm and clean up what the killed
    tasks left half-done (partial training files, truncated frames); returns the ids."""
    state = load_state(plan)
    ids = sorted({s["job_id"] for s in state["submissions"] if job_tasks(s["job_id"])})
    if ids:
        _slurm(["scancel", *ids])
    deadline = time.monotonic() + 30
    while ids and time.monotonic() < deadline:
        if not any(t["state"] in ACTIVE for i in ids for t in job_tasks(i).values()):
            break
        time.sleep(0.5)
    if plan.get("training"):
        folder = os.path.dirname(plan["training"]["tasks"][0]["result"])
        if os.path.isdir(folder):
            for name in os.listdir(folder):
                if ".part" in name:
                    os.unlink(os.path.join(folder, name))
    if plan.get("shot") and plan["shot"]["chunks"]:
        for f, why in farm_frames.verify(plan)["problems"].items():
            if why != "missing":
                os.unlink(farm.frame_path(plan, f))
    state["cancelled"] = True
    save_state(plan, state)
    return ids
