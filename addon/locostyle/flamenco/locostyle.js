// SPDX-License-Identifier: GPL-3.0-or-later
//
// LocoStyle crowd: a Flamenco job type.  Bake the crowd once (LocoStyle's `batch` in
// Blender: the characters generated, baked and staged into one .blend beside the
// frames), render that .blend in chunks, then encode a preview movie with Blender's
// sequencer.  Install: copy this file into the `scripts/` folder beside
// `flamenco-manager` and restart the Manager; the job type is then "locostyle".  The
// workers need the LocoStyle add-on installed and enabled in their Blender (the bake and
// the preview run its operators); the render tasks need only Blender.

const JOB_TYPE = {
    label: "LocoStyle Crowd",
    description: "Generate and bake a LocoStyle crowd once, render it in chunks, then a preview movie",
    settings: [
        // Settings for artists to determine:
        { key: "frames", type: "string", required: true,
          eval: "f'{C.scene.frame_start}-{C.scene.frame_end}'",
          description: "Frame range to render. Examples: '47', '1-30', '3, 5-10, 47-327'" },
        { key: "chunk_size", type: "int32", default: 10, visible: "submission",
          description: "Number of frames to render in one Blender render task" },
        { key: "locostyle_batch_args", type: "string", required: true, visible: "submission",
          eval: "C.scene.locostyle_farm.flamenco_batch_args",
          description: "The crowd: LocoStyle batch arguments (--library, --count, --style, --seed, --steps, --engine, ...)" },
        { key: "locostyle_bake", type: "bool", default: true, visible: "submission",
          description: "Bake the crowd on the farm first; off: render the submitted file as it is" },
        { key: "locostyle_addon", type: "string", default: "locostyle", visible: "submission",
          description: "Module name of the LocoStyle add-on on the workers (bl_ext.REPO.locostyle as an extension)" },

        // render_output_root + add_path_components determine the value of render_output_path.
        { key: "render_output_root", type: "string", subtype: "dir_path", required: true, visible: "submission",
          description: "Base directory of where render output is stored. Will have some job-specific parts appended to it" },
        { key: "add_path_components", type: "int32", required: true, default: 0, propargs: {min: 0, max: 32}, visible: "submission",
          description: "Number of path components of the current blend file to use in the render output path" },
        { key: "render_output_path", type: "string", subtype: "file_path", editable: false,
          eval: "str(Path(abspath(settings.render_output_root), last_n_dir_parts(settings.add_path_components), jobname, '{timestamp}', '######'))",
          description: "Final file path of where render output will be saved" },

        // Automatically evaluated settings:
        { key: "blendfile", type: "string", required: true, description: "Path of the Blend file to render", visible: "web" },
        { key: "fps", type: "float", eval: "C.scene.render.fps / C.scene.render.fps_base", visible: "hidden" },
        { key: "format", type: "string", required: true, eval: "C.scene.render.image_settings.file_format", visible: "web" },
        { key: "image_file_extension", type: "string", required: true, eval: "C.scene.render.file_extension", visible: "hidden",
          description: "File extension used when rendering images" },
    ]
};

// File formats that would cause rendering to video: the chunks must be images.
const videoFormats = ['FFMPEG', 'AVI_RAW', 'AVI_JPEG'];

function compileJob(job) {
    print("LocoStyle crowd job submitted");
    const settings = job.settings;
    if (videoFormats.indexOf(settings.format) >= 0) {
        throw `This job type only renders images, and not "${settings.format}"`;
    }
    const renderOutput = renderOutputPath(job);
    // Show the actually-used render output when the job is investigated later.
    settings.render_output_path = renderOutput;
    const renderDir = path.dirname(renderOutput);
    const bakedFile = path.join(renderDir, "locostyle_crowd.blend");

    let bakeTask = null;
    if (settings.locostyle_bake) {
        bakeTask = authorBakeTask(settings, bakedFile);
        job.addTask(bakeTask);
    }
    const renderFile = bakeTask ? bakedFile : settings.blendfile;
    const renderTasks = authorRenderTasks(settings, renderFile, renderDir, renderOutput);
    for (const rt of renderTasks) {
        if (bakeTask) {
            rt.addDependency(bakeTask);
        }
        job.addTask(rt);
    }
    const previewTask = authorPreviewTask(settings, renderDir, renderOutput);
    for (const rt of renderTasks) {
        previewTask.addDependency(rt);
    }
    job.addTask(previewTask);
}

// Do field replacement on the render output path.
function renderOutputPath(job) {
    let path = job.settings.render_output_path;
    if (!path) {
        throw "no render_output_path setting!";
    }
    return path.replace(/{([^}]+)}/g, (match, group0) => {
        switch (group0) {
        case "timestamp":
            return formatTimestampLocal(job.created);
        default:
            return match;
        }
    });
}

// The bake: LocoStyle's batch operator opens the submitted file as the scene to build
// on (--scene-file), generates and bakes the crowd and saves it beside the frames.
function authorBakeTask(settings, bakedFile) {
    const batchArgs = shellSplit(settings.locostyle_batch_args);
    const task = author.Task("locostyle-bake", "blender");
    const command = author.Command("blender-render", {
        exe: "{blender}",
        exeArgs: "{blenderArgs}",
        argsBefore: ["--addons", settings.locostyle_addon || "locostyle"],
        blendfile: settings.blendfile,
        args: [
            "--python-exit-code", "1",
            "--python-expr", "import bpy; bpy.ops.locostyle.batch()",
            "--",
        ].concat(batchArgs, ["--scene-file", settings.blendfile, "--out", bakedFile]),
    });
    task.addCommand(command);
    return task;
}

function authorRenderTasks(settings, renderFile, renderDir, renderOutput) {
    let renderTasks = [];
    let chunks = frameChunker(settings.frames, settings.chunk_size);
    for (let chunk of chunks) {
        const task = author.Task(`render-${chunk}`, "blender");
        const command = author.Command("blender-render", {
            exe: "{blender}",
            exeArgs: "{blenderArgs}",
            argsBefore: [],
            blendfile: renderFile,
            args: [
                "--render-output", path.join(renderDir, path.basename(renderOutput)),
                "--render-format", settings.format,
                "--render-frame", chunk.replaceAll("-", ".."), // Convert to Blender frame range notation.
            ]
        });
        task.addCommand(command);
        renderTasks.push(task);
    }
    return renderTasks;
}

// The preview: LocoStyle's farm_preview operator encodes the frames with Blender's
// sequencer (no FFmpeg needed on the workers).  It reads Blender-numbered frames, so
// the frames of the whole range are given by their first and last numbers.
function authorPreviewTask(settings, renderDir, renderOutput) {
    const all = frameChunker(settings.frames, 1);
    const first = all[0];
    const last = all.slice(-1)[0];
    const stem = path.stem(settings.blendfile).replace('.flamenco', '');
    const task = author.Task("locostyle-preview", "blender");
    const command = author.Command("blender-render", {
        exe: "{blender}",
        exeArgs: "{blenderArgs}",
        argsBefore: ["--addons", settings.locostyle_addon || "locostyle"],
        blendfile: "",
        args: [
            "--python-exit-code", "1",
            "--python-expr", "import bpy; bpy.ops.locostyle.farm_preview()",
            "--",
            "--frames-dir", renderDir,
            "--pattern", path.basename(renderOutput) + (settings.image_file_extension || ".png"),
            "--first", first, "--last", last,
            "--fps", `${settings.fps || 30}`,
            "--out", path.join(renderDir, `${stem}-${first}-${last}.mp4`),
        ],
    });
    task.addCommand(command);
    return task;
}
