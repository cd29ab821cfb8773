// A stand-in for Flamenco Manager's job compiler, for tests: it runs a job-type script
// with exactly the documented globals of Flamenco's compiler VM (print, alert,
// frameChunker, frameCount, formatTimestampLocal, shellSplit, and the author and path
// modules; method names as goja maps them: addTask, addCommand, addDependency), compiles
// one job and prints its tasks as JSON, with the Manager's variables ({blender},
// {blenderArgs}) expanded and each blender-render command's command line as a Worker
// assembles it: exe, exeArgs split like a shell, argsBefore, blendfile (when not empty),
// args.
//
//   node flamenco_harness.js JOBTYPE.js SETTINGS.json [--var NAME=VALUE]...
//
// Errors (a missing required setting, a bad frame range, an exception in the script)
// are printed to stderr and end with status 1.
"use strict";
const fs = require("fs");
const nodePath = require("path");
const vm = require("vm");

function fail(message) {
    process.stderr.write(`flamenco harness: ${message}\n`);
    process.exit(1);
}

// ---- frame ranges (Flamenco's jsFrameChunker / frameRangeExplode / frameRangeMerge) ----
function frameRangeExplode(frameRange) {
    const frames = new Set();
    const text = String(frameRange).replaceAll("..", "-");
    for (const part of text.split(",")) {
        const startEnd = part.split("-");
        const parse = (s) => {
            const t = s.trim();
            if (!/^[+-]?\d+$/.test(t)) throw new Error(`invalid range "${frameRange}": ${part}`);
            return parseInt(t, 10);
        };
        if (startEnd.length === 1) {
            frames.add(parse(startEnd[0]));
        } else if (startEnd.length === 2) {
            const a = parse(startEnd[0]), b = parse(startEnd[1]);
            for (let f = a; f <= b; f++) frames.add(f);
        } else {
            throw new Error(`invalid range "${frameRange}": ${part}`);
        }
    }
    return Array.from(frames).sort((x, y) => x - y);
}

function frameRangeMerge(frames) {
    const ranges = [];
    const appendRange = (from, to) => {
        if (from === to) ranges.push(String(from));
        else if (from + 1 === to) ranges.push(String(from), String(to));
        else ranges.push(`${from}-${to}`);
    };
    let start = frames[0], prev = frames[0];
    for (const f of frames) {
        if (f > prev + 1) {
            appendRange(start, prev);
            start = f;
        }
        prev = f;
    }
    appendRange(start, frames[frames.length - 1]);
    return ranges.join(",");
}

function frameChunker(frameRange, chunkSize) {
    frameRange = String(frameRange).trim();
    if (frameRange.length === 0) throw new Error(`invalid range "${frameRange}": empty range`);
    if (!(chunkSize >= 1)) throw new Error(`invalid chunk size, must be positive number: ${chunkSize}`);
    const frames = frameRangeExplode(frameRange);
    if (frames.length === 0) throw new Error(`invalid range "${frameRange}": empty range`);
    const chunks = [];
    for (let i = 0; i < frames.length; i += chunkSize) {
        chunks.push(frameRangeMerge(frames.slice(i, Math.min(i + chunkSize, frames.length))));
    }
    return chunks;
}

function frameCount(frameRange) {
    return frameRangeExplode(frameRange).length;
}

// ---- formatTimestampLocal ("2006-01-02_150405" in local time) and shellSplit ----
function formatTimestampLocal(date) {
    const d = date instanceof Date ? date : new Date(date);
    const p = (n) => String(n).padStart(2, "0");
    return `${d.getFullYear()}-${p(d.getMonth() + 1)}-${p(d.getDate())}_${p(d.getHours())}${p(d.getMinutes())}${p(d.getSeconds())}`;
}

function shellSplit(text) {
    const out = [];
    let cur = "", inWord = false, quote = null;
    for (let i = 0; i < text.length; i++) {
        const c = text[i];
        if (quote === "'") {
            if (c === "'") quote = null; else cur += c;
        } else if (quote === '"') {
            if (c === '"') quote = null;
            else if (c === "\\" && i + 1 < text.length && '"\\$`'.includes(text[i + 1])) cur += text[++i];
            else cur += c;
        } else if (c === "'" || c === '"') {
            quote = c; inWord = true;
        } else if (c === "\\") {
            if (i + 1 < text.length) cur += text[++i];
            inWord = true;
        } else if (/\s/.test(c)) {
            if (inWord) { out.push(cur); cur = ""; inWord = false; }
        } else {
            cur += c; inWord = true;
        }
    }
    if (quote) throw new Error(`shellSplit: unclosed quote in ${JSON.stringify(text)}`);
    if (inWord) out.push(cur);
    return out;
}

// ---- the author module (AuthoredTask / AuthoredCommand) ----
let taskCounter = 0;
const author = {
    Task(name, taskType) {
        name = String(name || "").trim();
        taskType = String(taskType || "").trim();
        if (!name) throw new Error("author.Task(name, type): name is required");
        if (!taskType) throw new Error("author.Task(name, type): type is required");
        return {
            uuid: `task-${++taskCounter}`, name, type: taskType, priority: 50, commands: [], dependencies: [],
            addCommand(cmd) { this.commands.push(cmd); },
            addDependency(dep) { this.dependencies.push(dep); },
        };
    },
    Command(cmdName, parameters, totalStepCount) {
        return { name: cmdName, parameters: parameters, totalStepCount: totalStepCount || 0 };
    },
};

// ---- the path module (crosspath: forward slashes) ----
const path = {
    basename: (p) => nodePath.posix.basename(String(p).replaceAll("\\", "/")),
    dirname: (p) => nodePath.posix.dirname(String(p).replaceAll("\\", "/")),
    join: (...parts) => nodePath.posix.join(...parts.map((x) => String(x).replaceAll("\\", "/"))),
    stem: (p) => { const b = path.basename(p); const e = nodePath.posix.extname(b); return e ? b.slice(0, -e.length) : b; },
};

// ---- main ----
const argv = process.argv.slice(2);
if (argv.length < 2) fail("usage: node flamenco_harness.js JOBTYPE.js SETTINGS.json [--var NAME=VALUE]...");
const variables = {};
for (let i = 2; i < argv.length; i++) {
    if (argv[i] === "--var" && i + 1 < argv.length) {
        const [k, ...v] = argv[++i].split("=");
        variables[k] = v.join("=");
    } else fail(`unknown argument ${argv[i]}`);
}
const source = fs.readFileSync(argv[0], "utf8");
const submitted = JSON.parse(fs.readFileSync(argv[1], "utf8"));
const logs = [];
const context = vm.createContext({
    print: (...a) => logs.push(a.map(String).join(" ")),
    alert: (...a) => logs.push("ALERT " + a.map(String).join(" ")),
    frameChunker, frameCount, formatTimestampLocal, shellSplit, author, path,
});
try {
    // const/function declarations of a script are read back as the VM's globals
    vm.runInContext(source + "\n;globalThis.__JOB_TYPE = JOB_TYPE; globalThis.__compileJob = compileJob;",
                    context, { filename: nodePath.basename(argv[0]) });
} catch (e) {
    fail(`the job type script failed to load: ${e && e.message ? e.message : e}`);
}
const JOB_TYPE = context.__JOB_TYPE;
if (!JOB_TYPE || typeof JOB_TYPE.label !== "string" || !Array.isArray(JOB_TYPE.settings)) {
    fail("the script does not define a proper JOB_TYPE object (label, settings)");
}
if (typeof context.__compileJob !== "function") fail("the script does not define a compileJob(job) function");
const allowedKeys = new Set(["key", "type", "subtype", "choices", "propargs", "description", "default", "eval",
                             "evalInfo", "visible", "required", "editable", "label"]);
const settings = {};
for (const s of JOB_TYPE.settings) {
    for (const k of Object.keys(s)) if (!allowedKeys.has(k)) fail(`setting ${s.key}: unknown field '${k}'`);
    if (!s.key || !["string", "int32", "float", "bool"].includes(s.type)) fail(`setting ${JSON.stringify(s)}: key and type (string, int32, float, bool) are required`);
    if ("default" in s) settings[s.key] = s.default;
}
Object.assign(settings, submitted.settings || {});
for (const s of JOB_TYPE.settings) {
    if (s.required && (settings[s.key] === undefined || settings[s.key] === "")) fail(`required setting '${s.key}' is missing`);
}
const job = {
    name: submitted.name || "job", type: nodePath.basename(argv[0], ".js").replaceAll("_", "-"), priority: 50,
    created: submitted.created ? new Date(submitted.created) : new Date(), settings, metadata: submitted.metadata || {},
    tasks: [],
    addTask(task) { this.tasks.push(task); },
};
try {
    context.__compileJob(job);
} catch (e) {
    fail(`compileJob failed: ${e && e.message ? e.message : e}`);
}

const expand = (value) => {
    if (typeof value === "string") return value.replace(/{([^}]+)}/g, (m, name) => (name in variables ? variables[name] : m));
    if (Array.isArray(value)) return value.map(expand);
    return value;
};
const tasks = job.tasks.map((t) => ({
    name: t.name, type: t.type, priority: t.priority,
    dependencies: t.dependencies.map((d) => d.name),
    commands: t.commands.map((c) => {
        const parameters = {};
        for (const [k, v] of Object.entries(c.parameters)) parameters[k] = expand(v);
        const cmd = { name: c.name, parameters, totalStepCount: c.totalStepCount };
        if (c.name === "blender-render") {
            for (const k of ["argsBefore", "args"]) {
                if (!Array.isArray(parameters[k]) || !parameters[k].every((x) => typeof x === "string")) {
                    fail(`task ${t.name}: '${k}' is not a list of strings`);
                }
            }
            if (!parameters.exe) fail(`task ${t.name}: missing 'exe' parameter`);
            if (typeof parameters.blendfile !== "string") fail(`task ${t.name}: 'blendfile' is not a string`);
            cmd.argv = [parameters.exe, ...shellSplit(parameters.exeArgs || ""), ...parameters.argsBefore,
                        ...(parameters.blendfile ? [parameters.blendfile] : []), ...parameters.args];
        }
        return cmd;
    }),
}));
process.stdout.write(JSON.stringify({
    job_type: { name: job.type, label: JOB_TYPE.label, description: JOB_TYPE.description,
                settings: JOB_TYPE.settings.map((s) => s.key) },
    settings: job.settings, tasks, log: logs,
}, null, 1) + "\n");
