"""Style training on a farm: one task per style, each into its own file, then one merge
of all of them into the library (atomic: a temp file verified, then ``os.replace``;
whatever fails, the library is either the old one or the merged one)."""
from __future__ import annotations

import os
import shutil
from dataclasses import replace
from typing import List

import numpy as np

from . import farm


def train_task(plan: dict, index: int, progress=None) -> str:
    """Train style ``index`` of the plan: a private copy of the library gets the style
    (``training.add_style``) and is renamed to the task's result file only once whole.
    Returns the result path."""
    from . import training

    tr = plan.get("training")
    if not tr:
        raise farm.FarmError("this plan trains no styles (make it with --train NAME=FILES)")
    if not 0 <= index < len(tr["tasks"]):
        raise farm.FarmError(f"training task {index} does not exist (the plan has 0-{len(tr['tasks']) - 1})")
    task = tr["tasks"][index]
    out = task["result"]
    os.makedirs(os.path.dirname(out), exist_ok=True)
    tmp = f"{out}.part{os.getpid()}"
    shutil.copyfile(plan["library"], tmp)
    try:
        from .library import Library

        st = training.TrainSettings.from_dict(Library.load(tmp).settings)
        st = replace(st, threads=int(tr.get("threads") or 1))
        training.add_style(tmp, task["name"], task["examples"], epochs=tr.get("epochs"),
                           settings=st, progress=progress)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out


def pending_styles(plan: dict) -> List[int]:
    """Indices of the training tasks without a result file."""
    return [k for k, t in enumerate(plan["training"]["tasks"]) if not os.path.isfile(t["result"])]


def merged(plan: dict) -> bool:
    """Whether the merge ran after the last training result was written."""
    tr = plan["training"]
    marker = tr["merged"]
    if not os.path.isfile(marker) or pending_styles(plan):
        return False
    newest = max(os.path.getmtime(t["result"]) for t in tr["tasks"])
    return os.path.getmtime(marker) >= newest


def merge(plan: dict):
    """Merge every trained style into the plan's library at once; returns the merged
    Library.  Refuses (the library untouched) when a style's result is missing or was
    trained from another library."""
    from .library import Library

    tr = plan.get("training")
    if not tr:
        raise farm.FarmError("this plan trains no styles (make it with --train NAME=FILES)")
    missing = [tr["tasks"][k]["name"] for k in pending_styles(plan)]
    if missing:
        raise farm.FarmError(f"cannot merge: no result yet for style(s) {', '.join(missing)} "
                             f"(their training tasks failed or have not run); the library "
                             f"'{plan['library']}' was left as it was")
    base = Library.load(plan["library"])
    for task in tr["tasks"]:
        part = Library.load(task["result"])
        name = task["name"]
        if name not in part.style_models:
            raise farm.FarmError(f"'{task['result']}' does not hold style '{name}'")
        if (not np.array_equal(part.convae_params, base.convae_params)
                or sorted(part.primitives) != sorted(base.primitives)):
            raise farm.FarmError(f"'{task['result']}' (style '{name}') was trained from another library "
                                 f"than '{plan['library']}'; the library was left as it was")
        base.set_style(part.style_models[name])
        if name in part.smoothing:
            base.smoothing[name] = part.smoothing[name]
        else:
            base.smoothing.pop(name, None)
    lib_path = plan["library"]
    tmp = os.path.join(os.path.dirname(lib_path), f".{os.path.basename(lib_path)}.merge{os.getpid()}")
    try:
        base.save(tmp)
        check = Library.load(tmp)          # the whole file reads back before it replaces the library
        absent = [t["name"] for t in tr["tasks"] if t["name"] not in check.styles]
        if absent:
            raise farm.FarmError(f"the merged library lost style(s) {', '.join(absent)}")
        os.replace(tmp, lib_path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    farm.write_json(tr["merged"], {"library": lib_path, "styles": [t["name"] for t in tr["tasks"]]})
    merged_lib = Library.load(lib_path)
    return merged_lib
