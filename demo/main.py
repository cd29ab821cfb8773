#!/usr/bin/env python3
"""The LocoStyle demo after set-up (``bash demo.sh`` installs, builds, then runs this).

Steps, each reusing what an earlier run already built:

1. samples   the bundled procedural walks in samples/bvh (regenerated if missing);
2. library   a small neutral library trained on the neutral walks
             (``python3 -m locostyle train``), then three styles added from the style
             clips (``python3 -m locostyle add-style``): out/demo_library.lsl;
3. report    loss curves and the training summary: out/report.png;
4. crowd     a crowd walking along a path in three styles, built, baked, saved and
             rendered by headless Blender (demo/blender_scene.py): out/demo.blend,
             out/preview.png and, where Blender has FFmpeg, out/preview.mp4; the crowd
             report out/crowd_report.json/.png.

Every file is written under a temporary name and renamed when complete, so Ctrl-C
never leaves a broken output; the next run continues from what is complete.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PY = "/usr/bin/python3" if os.path.exists("/usr/bin/python3") else sys.executable
BLENDER = os.environ.get("LOCOSTYLE_BLENDER", "blender")
STYLES = ("old", "proud", "tired")

# Training sizes: (preset, autoencoder epochs, VAE epochs, CVAE epochs per style).
FULL = {"preset": "small", "epochs_ae": None, "epochs_vae": None, "epochs_style": None,
        "count": 12, "resolution": "1280x720", "candidates": 120, "length": 14.0}
QUICK = {"preset": "tiny", "epochs_ae": 2, "epochs_vae": 4, "epochs_style": 2,
         "count": 6, "resolution": "480x270", "candidates": 20, "length": 7.0}

T0 = time.perf_counter()
TTY = sys.stdout.isatty()


def say(msg: str) -> None:
    print(f"[{elapsed()}] {msg}", flush=True)


def elapsed() -> str:
    s = int(time.perf_counter() - T0)
    return f"{s // 60:2d}:{s % 60:02d}"


class DemoError(RuntimeError):
    """A step failed; the message says which and where its log is."""


# ---------------------------------------------------------------------------------------
# running the steps' commands with live progress
def run(cmd, log_path: Path, label: str, env=None, show=None) -> None:
    """Run cmd, write its whole output to log_path, show progress lines on the console."""
    log_path.parent.mkdir(parents=True, exist_ok=True)
    full_env = dict(os.environ)
    full_env["PYTHONPATH"] = str(ROOT / "addon") + (
        os.pathsep + full_env["PYTHONPATH"] if full_env.get("PYTHONPATH") else "")
    full_env.update(env or {})
    last_shown = 0.0
    with open(log_path, "w", encoding="utf-8") as log:
        log.write("$ " + " ".join(str(c) for c in cmd) + "\n")
        proc = subprocess.Popen([str(c) for c in cmd], cwd=ROOT, env=full_env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                bufsize=1, errors="replace")
        try:
            for raw in proc.stdout:
                for line in raw.replace("\r", "\n").splitlines():
                    log.write(line + "\n")
                    text = line.strip()
                    if not text or (show is not None and not show(text)):
                        continue
                    now = time.perf_counter()
                    important = text.startswith(("wrote ", "added style", "[blender]",
                                                 "ERROR", "Error", "Traceback"))
                    if TTY and not important:         # one status line, rewritten
                        sys.stdout.write(f"\r[{elapsed()}]   {label}: {text[:110]:<110}")
                        sys.stdout.flush()
                    elif important or now - last_shown > 10.0:
                        if TTY:
                            sys.stdout.write("\r" + " " * 130 + "\r")
                        print(f"[{elapsed()}]   {label}: {text[:150]}", flush=True)
                        last_shown = now
            rc = proc.wait()
        except KeyboardInterrupt:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            raise
    if TTY:
        sys.stdout.write("\r" + " " * 130 + "\r")
    if rc != 0:
        tail = log_path.read_text(encoding="utf-8", errors="replace").splitlines()[-15:]
        raise DemoError(f"{label} failed (exit {rc}); last lines of {log_path}:\n    "
                        + "\n    ".join(tail))


# ---------------------------------------------------------------------------------------
# step 1: samples
def load_generator():
    import importlib.util

    spec = importlib.util.spec_from_file_location("locostyle_samples_generate",
                                                  ROOT / "samples" / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def ensure_samples(folder: Path) -> list:
    sys.path.insert(0, str(ROOT / "addon"))
    gen = load_generator()
    expected = [s.name for s in gen.sample_set()]
    missing = [n for n in expected if not (folder / n).is_file()]
    if missing:
        say(f"samples: generating {len(missing)} missing BVH files into {folder} ...")
        run([PY, ROOT / "samples" / "generate.py", "--out", folder], LOGS / "samples.log",
            "samples")
    say(f"samples: {len(expected)} walks in {rel(folder)} "
        f"({sum(1 for n in expected if '_normal_' in n)} neutral, "
        f"{len(expected) - sum(1 for n in expected if '_normal_' in n)} style clips)")
    return [folder / n for n in expected]


def digest(paths) -> str:
    h = hashlib.sha256()
    for p in paths:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


# ---------------------------------------------------------------------------------------
# step 2: library
def read_json(path: Path):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def write_json(path: Path, data) -> None:
    tmp = path.with_name(".partial_" + path.name)
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True), encoding="utf-8")
    os.replace(tmp, path)


def build_library(cfg: dict, samples: list, out: Path) -> Path:
    final = out / "demo_library.lsl"
    final_stamp = out / "demo_library.json"
    work = out / ".work"
    work.mkdir(parents=True, exist_ok=True)
    neutral_files = [p for p in samples if "_normal_" in p.name]
    key = {"samples": digest(samples), "preset": cfg["preset"], "epochs_ae": cfg["epochs_ae"],
           "epochs_vae": cfg["epochs_vae"], "epochs_style": cfg["epochs_style"]}
    wanted = dict(key, styles=list(STYLES))
    if final.is_file() and read_json(final_stamp) == wanted:
        say(f"library: reusing {rel(final)} (styles neutral, {', '.join(STYLES)})")
        return final

    neutral = work / "neutral.lsl"
    neutral_stamp = work / "neutral.json"
    if neutral.is_file() and read_json(neutral_stamp) == key:
        say(f"library: reusing the neutral library {rel(neutral)}")
    else:
        say(f"library: training on {len(neutral_files)} neutral walks "
            f"(preset {cfg['preset']}) ...")
        cmd = [PY, "-m", "locostyle", "train", "--data", *neutral_files, "--style-filter", "",
               "--preset", cfg["preset"], "--seed", "0", "--threads", str(cfg["threads"]),
               "--out", work / ".partial_neutral.lsl"]
        if cfg["epochs_ae"]:
            cmd += ["--epochs-ae", str(cfg["epochs_ae"])]
        if cfg["epochs_vae"]:
            cmd += ["--epochs", str(cfg["epochs_vae"])]
        t = time.perf_counter()
        run(cmd, LOGS / "train.log", "train")
        os.replace(work / ".partial_neutral.lsl", neutral)
        write_json(neutral_stamp, key)
        say(f"library: neutral library trained in {time.perf_counter() - t:.0f} s")

    styled = work / "styled.lsl"
    styled_stamp = work / "styled.json"
    state = read_json(styled_stamp)
    if not (styled.is_file() and state and state.get("key") == key):
        shutil.copyfile(neutral, work / ".partial_styled.lsl")
        os.replace(work / ".partial_styled.lsl", styled)
        state = {"key": key, "styles": []}
        write_json(styled_stamp, state)
    for style in STYLES:
        if style in state["styles"]:
            say(f"library: style '{style}' already added")
            continue
        examples = [p for p in samples if f"_{style}_" in p.name]
        say(f"library: adding style '{style}' from {len(examples)} example clips ...")
        cmd = [PY, "-m", "locostyle", "add-style", styled, "--name", style,
               "--threads", str(cfg["threads"]), "--examples", *examples]
        if cfg["epochs_style"]:
            cmd += ["--epochs", str(cfg["epochs_style"])]
        t = time.perf_counter()
        run(cmd, LOGS / f"add-style-{style}.log", f"style {style}")
        state["styles"].append(style)
        write_json(styled_stamp, state)
        say(f"library: style '{style}' added in {time.perf_counter() - t:.0f} s")
    os.replace(styled, final)
    write_json(final_stamp, wanted)
    styled_stamp.unlink(missing_ok=True)
    return final


# ---------------------------------------------------------------------------------------
def rel(p: Path) -> str:
    try:
        return str(Path(p).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


def size(p: Path) -> str:
    n = p.stat().st_size
    return f"{n / 1e6:.1f} MB" if n >= 1e5 else f"{n / 1e3:.0f} kB"


def remove_partials(out: Path) -> None:
    for p in list(out.rglob(".partial_*")):
        try:
            p.unlink()
        except OSError:
            pass


LOGS = ROOT / "out" / "logs"


def main(argv=None) -> int:
    global LOGS
    ap = argparse.ArgumentParser(description="LocoStyle demo (run by demo.sh)")
    ap.add_argument("--out", type=Path, default=ROOT / "out", help="output folder (default out/)")
    ap.add_argument("--samples", type=Path, default=ROOT / "samples" / "bvh")
    ap.add_argument("--quick", action="store_true",
                    help="tiny training, 6 characters, small render (the test suite's demo)")
    ap.add_argument("--count", type=int, help="characters in the crowd (default 12)")
    ap.add_argument("--no-video", action="store_true", help="skip the video")
    ap.add_argument("--threads", type=int, default=1,
                    help="BLAS threads for training (default 1; 2 helps only on idle cores; "
                         "the library is the same for any count)")
    args = ap.parse_args(argv)
    cfg = dict(QUICK if args.quick else FULL)
    if args.count:
        cfg["count"] = args.count
    cfg["threads"] = max(1, args.threads)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    LOGS = out / "logs"
    LOGS.mkdir(exist_ok=True)
    try:
        say("LocoStyle demo: samples -> library -> report -> crowd in Blender")
        samples = ensure_samples(args.samples.resolve())
        library = build_library(cfg, samples, out)

        say("report: loss curves and training summary ...")
        run([PY, ROOT / "demo" / "report.py", "--library", library, "--logs", LOGS,
             "--out", out / "report.png"], LOGS / "report.log", "report")
        say(f"report: {rel(out / 'report.png')}")

        say(f"crowd: {cfg['count']} characters in styles {', '.join(STYLES)} "
            "walking along a path (Blender) ...")
        cmd = [BLENDER, "-b", "--factory-startup", "--python-use-system-env",
               "--python-exit-code", "1", "--python", ROOT / "demo" / "blender_scene.py", "--",
               "--library", library, "--out", out, "--styles", ",".join(STYLES),
               "--count", str(cfg["count"]), "--resolution", cfg["resolution"],
               "--candidates", str(cfg["candidates"]), "--length", str(cfg["length"])]
        if not (args.quick or args.no_video):
            cmd.append("--video")
        run(cmd, LOGS / "blender.log", "blender",
            show=lambda s: s.startswith(("[blender]", "Error", "Traceback")))
    except KeyboardInterrupt:
        remove_partials(out)
        print(f"\n[{elapsed()}] interrupted: finished outputs are kept, nothing half-written "
              "is left; run again to continue.", flush=True)
        return 130
    except DemoError as exc:
        remove_partials(out)
        print(f"[{elapsed()}] ERROR: {exc}", flush=True)
        return 1

    say("done. Outputs:")
    rows = [("library", out / "demo_library.lsl"), ("training report", out / "report.png"),
            ("Blender scene", out / "demo.blend"), ("preview image", out / "preview.png"),
            ("crowd report", out / "crowd_report.png"),
            ("preview video", out / "preview.mp4"), ("logs", LOGS)]
    for label, p in rows:
        if p.exists():
            print(f"    {label:16s} {rel(p)}" + (f"  ({size(p)})" if p.is_file() else ""))
    print(f"  open the scene with:  blender {rel(out / 'demo.blend')}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
