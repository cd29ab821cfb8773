"""Long core work (training, adding a style) off Blender's main thread.

A ``Job`` runs a function in a worker thread; the function gets a progress callback
``progress(stage, fraction, message) -> bool`` (the core's convention: True cancels)
that only stores numbers under a lock.  The modal operator in ``operators.py`` polls
the job on a window-manager timer, copies the numbers into scene properties for
the panel, cancels on Esc, and applies the result on the main thread.  The worker
never touches ``bpy`` (the core releases the GIL in C, so the UI keeps running).

Headless Blender never fires timers, so there ``run_sync`` does the same work
inline.

Known Blender 3.4 limit (tests/blender_ui/ui_jobs.py found it): while any other Python
thread runs, a script calling ``bpy.ops`` under ``context.temp_override(...)`` can crash
Blender (the override is read with the GIL released).  Plain ``bpy.ops`` calls, the UI
and the add-on's own operators are fine while a job runs.
"""
from __future__ import annotations

import threading
import time
import traceback
from typing import Any, Callable

Progress = Callable[[str, float, str], bool]


class Job:
    """One background computation with thread-safe progress and cancellation."""

    def __init__(self, name: str, work: Callable[[Progress], Any]):
        self.name = name
        self._work = work
        self._lock = threading.Lock()
        self._cancel = threading.Event()
        self.stage, self.fraction, self.message = "starting", 0.0, ""
        self.result: Any = None
        self.error: BaseException | None = None
        self.error_text = ""
        self.started = time.perf_counter()
        self._thread: threading.Thread | None = None

    def progress(self, stage: str, fraction: float, message: str = "") -> bool:
        """The callback handed to the core; returns True once cancel() was called."""
        with self._lock:
            self.stage, self.fraction, self.message = stage, float(fraction), message
        return self._cancel.is_set()

    def snapshot(self) -> tuple[str, float, str]:
        with self._lock:
            return self.stage, self.fraction, self.message

    def cancel(self) -> None:
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def _run(self) -> None:
        try:
            self.result = self._work(self.progress)
        except BaseException as exc:  # handed to the main thread, which reports it
            self.error = exc
            self.error_text = "".join(traceback.format_exception_only(type(exc), exc)).strip()

    def start(self) -> "Job":
        self._thread = threading.Thread(target=self._run, name=f"locostyle-{self.name}", daemon=True)
        self._thread.start()
        return self

    def run_sync(self) -> "Job":
        self._run()
        return self

    @property
    def done(self) -> bool:
        return self._thread is None or not self._thread.is_alive()

    def join(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)


_ACTIVE: dict[str, Job] = {}


def active(name: str) -> Job | None:
    """The running job of that kind, if any."""
    job = _ACTIVE.get(name)
    return job if job is not None and not job.done else None


def register_job(job: Job) -> None:
    _ACTIVE[job.name] = job


def cancel_all(wait: float = 2.0) -> None:
    """Cancel every running job (on unregister) and wait a little for them."""
    for job in list(_ACTIVE.values()):
        job.cancel()
        job.join(wait)
    _ACTIVE.clear()
