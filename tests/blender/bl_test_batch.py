"""Batch crowds, training operators (headless: synchronous) and the worker-thread job."""
import os

import bpy

import blutil


def test_batch_builds_saves_and_renders():
    from locostyle.blender import batch

    folder = blutil.temp_dir()
    lib = blutil.train_tiny_library(folder)
    out, frames = folder / "crowd.blend", folder / "frames"
    assert batch.main(["blender", "--", "--library", str(lib), "--style", "proud:1,neutral:1", "--count", "3",
                       "--steps", "4", "--layout", "GRID", "--out", str(out), "--render", str(frames),
                       "--engine", "WORKBENCH", "--frames", "5-6", "--resolution", "160", "90"]) == 0
    assert out.is_file() and sorted(os.listdir(frames)) == ["frame_0005.png", "frame_0006.png"]
    assert all((frames / f).stat().st_size > 1000 for f in os.listdir(frames))
    # a bad library is reported and ends the run with a non-zero status
    try:
        batch.main(["blender", "--", "--library", str(folder / "missing.lsl"), "--out", str(folder / "x.blend")])
    except SystemExit as exc:
        assert exc.code == 1
    else:
        raise AssertionError("batch.main accepted a missing library")
    assert not (folder / "x.blend").exists()
    bpy.ops.wm.open_mainfile(filepath=str(out))
    rigs = [o for o in bpy.data.objects if o.type == 'ARMATURE']
    assert len(rigs) == 3 and all(r.animation_data and r.animation_data.action for r in rigs)
    styles = sorted(r.parent["locostyle_style"] for r in rigs)
    assert styles in (["neutral", "proud", "proud"], ["neutral", "neutral", "proud"])
    # the empties and constraints were removed after baking
    assert not [o for o in bpy.data.objects if o.get("locostyle_target")]


def test_train_and_add_style_operators_headless():
    blutil.enable_addon()
    folder = blutil.temp_dir()
    s = bpy.context.scene.locostyle
    s.data_dir = str(blutil.SAMPLES)
    s.library_path = str(folder / "ops.lsl")
    s.quality = 'TINY'
    assert bpy.ops.locostyle.train() == {'FINISHED'}
    assert (folder / "ops.lsl").is_file()
    assert [st.name for st in s.styles] == ["neutral"] and "joints" in s.library_info
    s.new_style = "tired"
    s.style_examples = str(sorted(blutil.SAMPLES.glob("*_walk_tired_*.bvh"))[0])
    assert bpy.ops.locostyle.add_style() == {'FINISHED'}
    assert [st.name for st in s.styles] == ["neutral", "tired"]
    assert s.styles["tired"].n_clips == 1 and "tired" in s.styles["tired"].clips
    # generate through the panel's operator
    s.style, s.count, s.steps = "tired", 2, 4
    assert bpy.ops.locostyle.generate() == {'FINISHED'}
    assert len([o for o in bpy.data.objects if o.type == 'ARMATURE']) == 2


def test_worker_job_runs_training_off_the_main_thread_and_cancels():
    import threading

    import locostyle
    from locostyle import training
    from locostyle.blender import jobs

    folder = blutil.temp_dir()
    files = sorted(blutil.SAMPLES.glob("*_walk_normal_*.bvh"))[:6]
    threads = set()

    def work(progress):
        def spy(stage, fraction, message):
            threads.add(threading.current_thread().name)
            return progress(stage, fraction, message)
        return training.train_library(files, folder / "bg.lsl", settings=training.TrainSettings.tiny(),
                                      progress=spy)

    job = jobs.Job("train", work).start()
    job.join(120)
    assert job.done and job.error is None and (folder / "bg.lsl").is_file()
    assert threads == {"locostyle-train"} and job.snapshot()[1] > 0.99
    # cancelling: the callback answers True, the core raises Cancelled, nothing is written
    job = jobs.Job("train", lambda progress: training.train_library(
        files, folder / "never.lsl", settings=training.TrainSettings.tiny(epochs_ae=200), progress=progress))
    job.cancel()
    job.start().join(120)
    assert isinstance(job.error, locostyle.Cancelled), job.error_text
    assert not (folder / "never.lsl").exists()


def test_modal_job_flow_with_simulated_timer_and_esc():
    """Headless Blender fires no timers, so drive the Train operator's modal handler by
    hand: progress reaches the panel's properties, the result is applied on the main
    thread, and Esc cancels a running job without writing the library."""
    import time
    from types import SimpleNamespace

    from locostyle import training
    from locostyle.blender import jobs, operators

    blutil.enable_addon()
    folder = blutil.temp_dir()
    s = bpy.context.scene.locostyle
    s.library_path = str(folder / "modal.lsl")
    files = sorted(blutil.SAMPLES.glob("*_walk_normal_*.bvh"))[:6]
    context = SimpleNamespace(scene=bpy.context.scene, screen=None,
                              window_manager=SimpleNamespace(event_timer_remove=lambda timer: None))
    reports = []

    def run(job_work, events):
        op = SimpleNamespace(_timer=None, report=lambda kind, msg: reports.append((kind, msg)))
        op.finish = lambda ctx, result: operators.LOCOSTYLE_OT_train.finish(op, ctx, result)
        op._complete = lambda ctx, job: operators._JobOperator._complete(op, ctx, job)
        op._job = jobs.Job("train", job_work).start()
        seen, result = [], {'PASS_THROUGH'}
        for kind in events:
            result = operators._JobOperator.modal(op, context, SimpleNamespace(type=kind, value='PRESS'))
            seen.append(s.job_progress)
        deadline = time.time() + 120
        while result == {'PASS_THROUGH'} or result == {'RUNNING_MODAL'}:
            assert time.time() < deadline, "the job did not finish"
            time.sleep(0.05)
            result = operators._JobOperator.modal(op, context, SimpleNamespace(type='TIMER', value='NOTHING'))
            seen.append(s.job_progress)
        return result, seen

    settings = training.TrainSettings.tiny()
    result, seen = run(lambda p: training.train_library(files, s.library_path, settings=settings, progress=p), [])
    assert result == {'FINISHED'} and (folder / "modal.lsl").is_file(), (result, reports, s.job_message)
    assert [st.name for st in s.styles] == ["neutral"] and s.job_progress == 1.0 and not s.job_running
    slow = training.TrainSettings.tiny(epochs_ae=500)
    result, _ = run(lambda p: training.train_library(files, folder / "never.lsl", settings=slow, progress=p),
                    ['TIMER', 'ESC'])
    assert result == {'CANCELLED'} and "cancelled" in s.job_message
    assert not (folder / "never.lsl").exists()


def test_batch_crowd_walks_along_a_curve_of_the_scene_file():
    """--scene-file with a curve, --layout CURVE --curve NAME --lanes 2: two characters
    start side by side across the curve's start (spacing apart) and walk along it."""
    import numpy as np

    from locostyle.blender import batch

    folder = blutil.temp_dir()
    lib = blutil.train_tiny_library(folder)
    data = bpy.data.curves.new("street", 'CURVE')
    data.dimensions = '3D'
    spline = data.splines.new('POLY')
    spline.points.add(1)
    spline.points[0].co = (0.0, 0.0, 0.0, 1.0)
    spline.points[1].co = (-7.0, 0.0, 0.0, 1.0)  # along -X
    curve = bpy.data.objects.new("street", data)
    bpy.context.scene.collection.objects.link(curve)
    scene_file = folder / "street.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene_file))
    out = folder / "walkers.blend"
    assert batch.main(["blender", "--", "--library", str(lib), "--count", "2", "--layout", "CURVE",
                       "--curve", "street", "--lanes", "2", "--spacing", "1.5", "--variation", "0",
                       "--scene-file", str(scene_file), "--out", str(out)]) == 0
    bpy.ops.wm.open_mainfile(filepath=str(out))
    rigs = sorted((o for o in bpy.data.objects if o.type == 'ARMATURE'), key=lambda o: o.name)
    assert len(rigs) == 2
    scene = bpy.context.scene
    starts, ends = [], []
    for obj in rigs:
        first, last = (int(f) for f in obj.animation_data.action.frame_range)
        for frame, into in ((first, starts), (last, ends)):
            scene.frame_set(frame)
            into.append(np.array(tuple(obj.matrix_world @ obj.pose.bones["Hips"].head)[:2]))
    # side by side across the start: x near 0, y = -0.75 and +0.75 (either order)
    assert all(abs(p[0]) < 0.05 for p in starts), starts
    assert abs(abs(starts[0][1] - starts[1][1]) - 1.5) < 0.05, starts
    # walked along -X most of the 7 m, staying in their lanes
    for s, e in zip(starts, ends):
        assert e[0] < -4.5 and abs(e[1] - s[1]) < 0.6, (s, e)


def test_old_format_and_lean_libraries_load_and_generate():
    """A library of the previous format (float32, library format 2) and the same library
    rewritten lean (format 3, float16 weights) load through the add-on's loader, under a
    second each, and generate characters in the style."""
    import time

    import locostyle.blender as lsb
    from locostyle.blender import crowd
    from locostyle.library import Library

    old = blutil.ROOT / "tests" / "data" / "library_store_v1.lib"
    folder = blutil.temp_dir()
    lean = folder / "lean.lsl"
    Library.load(old).save(lean, weights="fp16")
    for path, version in ((old, 2), (lean, 3)):
        t0 = time.perf_counter()
        lib = crowd.load_library(str(path))
        assert time.perf_counter() - t0 < 1.0
        assert lib.version == version and lib.styles == ["neutral", "proud"]
        rigs = lsb.generate(library=str(path), style="proud", count=2, layout="LINE", seed=1, steps=4)
        assert len(rigs) == 2 and all(r.type == 'ARMATURE' for r in rigs)
