"""The Render farm panel: its settings and operators (every one described, with units),
the plan it writes, the Flamenco job type it copies, the message without Flamenco's
add-on, and the sequencer preview the check step runs."""
import json
import os
import re

import bpy

import blutil


def test_farm_panel_settings_plan_and_flamenco():
    from locostyle.blender import farm_ops, panel_farm

    blutil.enable_addon()
    scene = bpy.context.scene
    assert hasattr(bpy.types, "VIEW3D_PT_locostyle_farm")
    f = scene.locostyle_farm
    for prop in panel_farm.LOCOSTYLE_PG_farm.bl_rna.properties:
        if prop.identifier in ("rna_type", "name"):
            continue
        assert prop.description and len(prop.description) > 15, f"property {prop.identifier} has no description"
    for cls in farm_ops.CLASSES:
        assert cls.__doc__ and len(cls.__doc__) > 20, f"{cls.__name__} has no description"
    for name in ("count", "frame_start", "chunk_size", "resolution_x", "samples", "cpus_per_task"):
        desc = panel_farm.LOCOSTYLE_PG_farm.bl_rna.properties[name].description
        assert re.search(r"\((characters|frame number|frames|pixels|samples|cores)\)", desc), \
            f"{name}: the unit is missing in '{desc}'"

    folder = blutil.temp_dir()
    lib = blutil.train_tiny_library(folder)
    scene.locostyle.library_path = str(lib)
    f.work_dir = str(folder / "farm")
    f.count, f.seed, f.styles, f.steps = 7, 3, "proud:1,neutral:2", 5
    f.frame_start, f.frame_end, f.chunk_size = 1, 25, 10
    f.engine, f.resolution_x, f.resolution_y = 'WORKBENCH', 64, 36
    plan = farm_ops.plan_from_panel(bpy.context)
    with open(folder / "farm" / "plan.json") as fh:
        saved = json.load(fh)
    assert saved["shot"]["chunks"] == [[1, 10], [11, 20], [21, 25]] == plan["shot"]["chunks"]
    args = saved["shot"]["batch_args"]
    assert args[args.index("--count") + 1] == "7" and args[args.index("--style") + 1] == "proud:1,neutral:2"
    assert saved["library"] == str(lib) and saved["blender"] == bpy.app.binary_path
    assert "--count 7" in f.flamenco_batch_args and "--stage" in f.flamenco_batch_args

    # Flamenco: the job type is copied; without Flamenco's add-on submitting explains why not
    f.backend = 'FLAMENCO'
    f.job_type_dir = str(folder)
    assert bpy.ops.locostyle.farm_write_job_type() == {'FINISHED'}
    with open(folder / "locostyle.js") as fh:
        assert "function compileJob(job)" in fh.read()
    assert not farm_ops.flamenco_available()
    try:
        result = bpy.ops.locostyle.farm_submit()
    except RuntimeError as exc:            # the operator's error report, raised in background mode
        assert "Flamenco's add-on is not enabled" in str(exc)
    else:
        assert result == {'CANCELLED'}
    f.job_type_dir = str(folder / "absent")
    try:
        result = bpy.ops.locostyle.farm_write_job_type()
    except RuntimeError as exc:
        assert "does not exist" in str(exc)
    else:
        assert result == {'CANCELLED'}


def test_farm_preview_encodes_frames_with_the_sequencer():
    from locostyle.blender import farm_ops

    if not bpy.app.build_options.codec_ffmpeg:
        raise blutil.Skip("this Blender has no FFmpeg")
    folder = blutil.temp_dir()
    for k in range(1, 5):
        img = bpy.data.images.new(f"f{k}", 32, 18)
        img.pixels.foreach_set([k / 4.0, 0.2, 0.5, 1.0] * (32 * 18))
        img.filepath_raw = str(folder / f"{k:06d}.png")
        img.file_format = 'PNG'
        img.save()
    out = farm_ops.encode_preview(str(folder), 1, 4, 24.0, str(folder / "p.mp4"), pattern="######.png")
    assert os.path.getsize(out) > 500 and open(out, "rb").read(8)[4:8] == b"ftyp"
    assert not [n for n in os.listdir(folder) if n.startswith(".")]       # the temp movie was renamed
    try:
        farm_ops.encode_preview(str(folder), 1, 5, 24.0, str(folder / "q.mp4"), pattern="######.png")
    except FileNotFoundError as exc:
        assert "1 frame(s) missing" in str(exc) and "000005.png" in str(exc)
    else:
        raise AssertionError("a missing frame was not reported")
