"""Render-farm plans: one crowd baked once, frame chunks for render tasks, one training
task per style (no ``bpy``; the Blender work runs in Blender processes this module
starts or writes the commands of).

A plan is a folder (``WORK``) holding ``plan.json``::

    {"format": "locostyle-farm-plan", "version": 1, "work_dir": ..., "library": ...,
     "blender": "blender", "addon_path": DIR | null, "addon_module": "locostyle",
     "python": "/usr/bin/python3",
     "shot": {"blend", "summary", "batch_args", "frames": [A, B], "chunks": [[a, b], ...],
              "output_dir", "engine", "resolution", "threads", "preview"} | null,
     "training": {"tasks": [{"name", "examples", "result"}], "epochs", "threads"} | null}

Stages, in order: ``train`` (one task per style, each into its own file) -> ``merge``
(all styles into the library at once, atomically) -> ``bake`` (the crowd into
``shot.blend`` with ``batch --stage``) -> ``render`` (one task per chunk, the .blend's
frames rendered by plain Blender) -> ``check`` (every frame present and whole, then a
preview).  ``farm_slurm`` schedules them on Slurm; the Flamenco job type
(``flamenco/locostyle.js``) does the bake, render and preview stages on Flamenco.
"""
from __future__ import annotations

import json
import os
import shlex
import sys
import time
from typing import Dict, List, Optional, Sequence, Tuple

PLAN_FORMAT = "locostyle-farm-plan"
PLAN_VERSION = 1
PLAN_FILE = "plan.json"
FRAME_PATTERN = "frame_####"
STAGES = ("train", "merge", "bake", "render", "check")


class FarmError(ValueError):
    """A user-facing farm error (bad plan, option or file): printed without a traceback."""


# ---- frames ----------------------------------------------------------------------------

def parse_frames(text: str) -> Tuple[int, int]:
    """'A-B' (inclusive) or 'A' -> (A, B); FarmError naming the value otherwise."""
    a, _, b = str(text).strip().partition("-")
    try:
        start, end = int(a), int(b or a)
    except ValueError:
        raise FarmError(f"--frames expects A-B (inclusive frame numbers), got '{text}'") from None
    if end < start:
        raise FarmError(f"--frames: the end frame {end} is before the start frame {start}")
    return start, end


def chunk_frames(start: int, end: int, chunks: Optional[int] = None,
                 chunk_size: Optional[int] = None) -> List[Tuple[int, int]]:
    """Split frames start..end (inclusive) into consecutive chunks: ``chunks`` of them as
    even as possible (the first ones one frame longer), or runs of ``chunk_size`` frames
    (the last one shorter), exactly one of the two."""
    if end < start:
        raise FarmError(f"frame range {start}-{end}: the end is before the start")
    n = end - start + 1
    if (chunks is None) == (chunk_size is None):
        raise FarmError("give exactly one of chunks (how many render tasks) or chunk_size (frames per task)")
    if chunks is not None:
        if chunks < 1:
            raise FarmError(f"chunks must be >= 1, got {chunks}")
        chunks = min(chunks, n)
        base, extra = divmod(n, chunks)
        out, f = [], start
        for k in range(chunks):
            m = base + (1 if k < extra else 0)
            out.append((f, f + m - 1))
            f += m
        return out
    if chunk_size < 1:
        raise FarmError(f"chunk_size must be >= 1 frame, got {chunk_size}")
    return [(f, min(f + chunk_size - 1, end)) for f in range(start, end + 1, chunk_size)]


def frame_path(plan: dict, frame: int) -> str:
    """The PNG file a render task writes for ``frame`` (Blender's ``frame_####`` naming)."""
    return os.path.join(plan["shot"]["output_dir"], f"frame_{frame:04d}.png")


def all_frames(plan: dict) -> List[int]:
    """Every frame number the plan renders."""
    return [f for a, b in plan["shot"]["chunks"] for f in range(a, b + 1)]


# ---- plans -----------------------------------------------------------------------------

def default_addon_path() -> str:
    """The folder holding this ``locostyle`` package (a checkout's ``addon/``)."""
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def parse_train(text: str) -> Tuple[str, List[str]]:
    """'NAME=FILE[,FILE...]' -> (NAME, [absolute files]); each file must exist."""
    name, sep, files = str(text).partition("=")
    name = name.strip()
    paths = [os.path.abspath(f.strip()) for f in files.split(",") if f.strip()]
    if not sep or not name or not paths:
        raise FarmError(f"--train expects NAME=FILE.bvh[,FILE.bvh...], got '{text}'")
    if "/" in name or name == "neutral":
        raise FarmError(f"--train: style name '{name}' is not allowed (no '/', not 'neutral')")
    for p in paths:
        if not os.path.isfile(p):
            raise FarmError(f"--train {name}: example file '{p}' does not exist")
    return name, paths


def make_plan(work_dir: str, library: str, *, shot_args: Optional[Sequence[str]] = None,
              frames: Optional[Tuple[int, int]] = None, chunks: Optional[int] = None,
              chunk_size: Optional[int] = None, engine: str = "WORKBENCH",
              resolution: Tuple[int, int] = (640, 360), samples: int = 16,
              train: Sequence[Tuple[str, Sequence[str]]] = (), train_epochs: Optional[int] = None,
              blender: str = "blender", addon_path: Optional[str] = None,
              addon_module: str = "locostyle", python: Optional[str] = None, threads: int = 0,
              preview: bool = True) -> dict:
    """Build a plan (a dict, see the module doc; not written yet: ``save_plan``).
    ``shot_args``: the ``batch`` arguments that choose the crowd (``--count``, ``--style``,
    ``--seed`` ...; None: no shot, training only); ``--library``, ``--out``, ``--stage``,
    ``--summary`` and the render settings are added here.  ``frames`` None: the bake's
    frame range, known only once baked (``bake_here``)."""
    work = os.path.abspath(work_dir)
    library = os.path.abspath(library)
    if shot_args is None and not train:
        raise FarmError("a plan needs a shot (--count N ...) or styles to train (--train NAME=FILES), or both")
    if not train and not os.path.isfile(library):
        raise FarmError(f"style library '{library}' does not exist")
    if train and not os.path.isfile(library):
        raise FarmError(f"style library '{library}' does not exist (styles are added to an existing library)")
    if threads < 0:
        raise FarmError(f"threads must be >= 0 (0: Blender's own choice), got {threads}")
    plan: Dict = {"format": PLAN_FORMAT, "version": PLAN_VERSION, "created": time.time(),
                  "work_dir": work, "library": library, "blender": blender,
                  "addon_path": os.path.abspath(addon_path) if addon_path else None,
                  "addon_module": addon_module, "python": python or sys.executable or "python3",
                  "shot": None, "training": None}
    if shot_args is not None:
        for forbidden in ("--library", "--out", "--render", "--summary", "--frames"):
            if forbidden in shot_args:
                raise FarmError(f"the crowd arguments must not contain {forbidden} (the plan sets it)")
        if engine not in ("WORKBENCH", "EEVEE", "CYCLES"):
            raise FarmError(f"engine must be WORKBENCH, EEVEE or CYCLES, got '{engine}'")
        if min(resolution) < 4 or samples < 1:
            raise FarmError(f"resolution must be at least 4 x 4 pixels and samples >= 1, got "
                            f"{resolution[0]} x {resolution[1]}, {samples} samples")
        blend = os.path.join(work, "shot.blend")
        summary = os.path.join(work, "bake.json")
        batch_args = ["--library", library, *shot_args, "--engine", engine,
                      "--resolution", str(resolution[0]), str(resolution[1]), "--samples", str(samples),
                      "--stage", "--out", blend, "--summary", summary]
        plan["shot"] = {"blend": blend, "summary": summary, "batch_args": batch_args,
                        "frames": list(frames) if frames else None, "chunks": [],
                        "chunk_count": chunks, "chunk_size": chunk_size,
                        "output_dir": os.path.join(work, "frames"), "engine": engine,
                        "resolution": [int(resolution[0]), int(resolution[1])], "samples": samples,
                        "threads": int(threads),
                        "preview": os.path.join(work, "preview.mp4") if preview else None,
                        "check": os.path.join(work, "check.json")}
        if frames:
            set_frames(plan, frames)
    if train:
        names = [n for n, _ in train]
        if len(set(names)) != len(names):
            raise FarmError(f"--train: a style is given twice ({', '.join(names)})")
        out = os.path.join(work, "styles")
        plan["training"] = {"tasks": [{"name": n, "examples": [os.path.abspath(f) for f in files],
                                       "result": os.path.join(out, f"{n}.lsl")} for n, files in train],
                            "epochs": train_epochs, "threads": 1,
                            "merged": os.path.join(work, "merge.json")}
    return plan


def set_frames(plan: dict, frames: Tuple[int, int]) -> None:
    """Fix the shot's frame range and cut it into the planned chunks."""
    shot = plan["shot"]
    shot["frames"] = [int(frames[0]), int(frames[1])]
    count, size = shot.get("chunk_count"), shot.get("chunk_size")
    if count is None and size is None:
        count = 4
    shot["chunks"] = [list(c) for c in chunk_frames(frames[0], frames[1], count, size)]


def save_plan(plan: dict) -> str:
    """Write WORK/plan.json atomically (temp file + rename); returns its path."""
    path = os.path.join(plan["work_dir"], PLAN_FILE)
    os.makedirs(plan["work_dir"], exist_ok=True)
    write_json(path, plan)
    return path


def write_json(path: str, data) -> None:
    """Write JSON atomically: a temp file beside ``path``, then ``os.replace``."""
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(data, fh, indent=1)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def load_plan(where: str) -> dict:
    """Read a plan from WORK or WORK/plan.json; FarmError naming the file when it is not one."""
    path = os.path.join(where, PLAN_FILE) if os.path.isdir(where) else where
    if not os.path.isfile(path):
        raise FarmError(f"'{path}' does not exist: expected a farm folder made by 'farm plan' "
                        f"(or its {PLAN_FILE})")
    try:
        with open(path, encoding="utf-8") as fh:
            plan = json.load(fh)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FarmError(f"'{path}' is not a farm plan (not JSON: {exc})") from None
    if not isinstance(plan, dict) or plan.get("format") != PLAN_FORMAT:
        raise FarmError(f"'{path}' is not a farm plan (field 'format' is not '{PLAN_FORMAT}')")
    if plan.get("version") != PLAN_VERSION:
        raise FarmError(f"'{path}': plan version {plan.get('version')}, this LocoStyle reads {PLAN_VERSION}")
    for key in ("work_dir", "library", "blender", "python"):
        if not isinstance(plan.get(key), str):
            raise FarmError(f"'{path}': field '{key}' is missing or not a string")
    return plan


def stages(plan: dict) -> List[str]:
    """The plan's stages in order (a subset of ``STAGES``)."""
    out = []
    if plan.get("training"):
        out += ["train", "merge"]
    if plan.get("shot"):
        out += ["bake", "render", "check"]
    return out


def stage_size(plan: dict, stage: str) -> int:
    """How many tasks a stage has (array stages: styles or chunks; others 1)."""
    if stage == "train":
        return len(plan["training"]["tasks"])
    if stage == "render":
        return len(plan["shot"]["chunks"])
    return 1


# ---- commands --------------------------------------------------------------------------

def task_env(plan: dict) -> Dict[str, str]:
    """Environment additions of every task: PYTHONPATH to the add-on when it runs from a
    folder (a checkout) rather than installed in Blender on the workers."""
    return {"PYTHONPATH": plan["addon_path"]} if plan.get("addon_path") else {}


def blender_operator(plan: dict, operator: str, args: Sequence[str]) -> List[str]:
    """Blender running one of our operators headless with ``args`` after ``--``: with
    the add-on enabled from Blender's preferences (``--addons MODULE``), or registered
    from ``addon_path`` (a checkout; PYTHONPATH from ``task_env``)."""
    if plan.get("addon_path"):
        head = [plan["blender"], "-b", "--factory-startup", "--python-use-system-env"]
        expr = f"import locostyle; locostyle.register(); import bpy; bpy.ops.locostyle.{operator}()"
    else:
        head = [plan["blender"], "-b", "--addons", plan.get("addon_module") or "locostyle"]
        expr = f"import bpy; bpy.ops.locostyle.{operator}()"
    return [*head, "--python-exit-code", "1", "--python-expr", expr, "--", *args]


def bake_command(plan: dict) -> List[str]:
    """The bake: ``batch`` builds the crowd, stages it for rendering and saves shot.blend."""
    return blender_operator(plan, "batch", plan["shot"]["batch_args"])


def render_command(plan: dict, chunk: int, threads: Optional[int] = None) -> List[str]:
    """Render chunk ``chunk`` of the baked .blend with plain Blender (no add-on needed):
    PNG frames ``frame_####.png`` in the output folder; ``threads`` 0 = all cores."""
    shot = plan["shot"]
    if not 0 <= chunk < len(shot["chunks"]):
        raise FarmError(f"chunk {chunk} does not exist (the plan has chunks 0-{len(shot['chunks']) - 1})")
    a, b = shot["chunks"][chunk]
    t = shot.get("threads", 0) if threads is None else threads
    return [plan["blender"], "-b", "--factory-startup", shot["blend"],
            "-o", os.path.join(shot["output_dir"], FRAME_PATTERN), "-F", "PNG", "-x", "1",
            "-t", str(int(t)), "-s", str(a), "-e", str(b), "-a"]


def preview_command(plan: dict) -> List[str]:
    """Encode the rendered frames into the preview movie with Blender's sequencer."""
    shot = plan["shot"]
    a, b = shot["frames"]
    fps = (read_summary(plan) or {}).get("fps", shot.get("fps", 30))
    return blender_operator(plan, "farm_preview", ["--frames-dir", shot["output_dir"],
                                                   "--first", str(a), "--last", str(b),
                                                   "--fps", f"{float(fps):g}",
                                                   "--out", shot["preview"]])


def locostyle_command(plan: dict, *args: str) -> List[str]:
    """This package's command line on a worker (``python3 -m locostyle ...``)."""
    return [plan["python"], "-m", "locostyle", *args]


def shell_line(argv: Sequence[str]) -> str:
    """One command as a shell line (each argument quoted)."""
    return " ".join(shlex.quote(str(a)) for a in argv)


def run(argv: Sequence[str], plan: dict, log: Optional[str] = None) -> int:
    """Run a command with the plan's task environment; output to ``log`` (appended) or
    inherited; returns its exit status."""
    import subprocess

    env = dict(os.environ, **task_env(plan))
    if log:
        os.makedirs(os.path.dirname(log), exist_ok=True)
        with open(log, "a", encoding="utf-8") as fh:
            return subprocess.run(list(argv), env=env, stdout=fh, stderr=subprocess.STDOUT).returncode
    return subprocess.run(list(argv), env=env).returncode


def read_summary(plan: dict) -> Optional[dict]:
    """The bake's summary (bake.json) or None when the crowd is not baked yet."""
    shot = plan["shot"]
    if not (os.path.isfile(shot["summary"]) and os.path.isfile(shot["blend"])):
        return None
    with open(shot["summary"], encoding="utf-8") as fh:
        return json.load(fh)


def bake_here(plan: dict, log: Optional[str] = None) -> dict:
    """Bake the crowd on this machine now; fixes the frame range from the scene when the
    plan has none (clipped to it otherwise); returns the bake summary."""
    code = run(bake_command(plan), plan, log)
    summary = read_summary(plan) if code == 0 else None
    if summary is None:
        where = f" (log: {log})" if log else ""
        raise FarmError(f"the bake failed with status {code}{where}")
    shot = plan["shot"]
    shot["fps"] = summary["fps"]
    if shot["frames"] is None:
        set_frames(plan, (summary["frame_start"], summary["frame_end"]))
    return summary
