// ONNX Runtime's own per-node profile of a peers graph (CPU EP, all optimisations, 2 threads), summed
// by op type, with the RPN head's convs apart: the figures benchmarks/README compares with
// `mopt bench --per-op`.
//   node benchmarks/peers/ort_profile.js build/peers/camera/dense.onnx [THREADS] [RUNS]
"use strict";
const fs = require("fs");
const os = require("os");
const path = require("path");
const { ort, createSession, ortVersion } = require("./ort_session");

async function main() {
  const [model, threads = "2", runs = "5"] = process.argv.slice(2);
  if (!model) throw new Error("usage: ort_profile.js MODEL.onnx [THREADS] [RUNS]");
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), "ort-profile-"));
  const session = await createSession(model, threads, {
    enableProfiling: true,
    profileFilePrefix: path.join(dir, "profile"),
  });
  const meta = session.inputMetadata ? session.inputMetadata[0] : null;
  const shape = meta && meta.shape ? meta.shape.map(Number) : null;
  if (!shape || shape.some((d) => !(d > 0))) throw new Error(`${model}: input shape not fixed`);
  const x = new Float32Array(shape.reduce((a, b) => a * b, 1)).fill(0.5);
  const feeds = { [session.inputNames[0]]: new ort.Tensor("float32", x, shape) };
  const warmup = 3;
  for (let i = 0; i < warmup + Number(runs); ++i) await session.run(feeds);
  session.endProfiling();
  const file = fs.readdirSync(dir).find((f) => f.endsWith(".json"));
  const events = JSON.parse(fs.readFileSync(path.join(dir, file), "utf8"));
  fs.rmSync(dir, { recursive: true, force: true });
  const starts = events.filter((e) => e.cat === "Session" && e.name === "model_run").map((e) => e.ts);
  const since = starts[warmup];
  const byOp = {};
  let rpn = 0, total = 0;
  for (const e of events) {
    if (e.cat !== "Node" || !e.name.endsWith("_kernel_time") || e.ts < since) continue;
    const ms = e.dur / 1000 / Number(runs);
    const op = (e.args && e.args.op_name) || "?";
    byOp[op] = (byOp[op] || 0) + ms;
    if (op === "Conv" && e.name.startsWith("/rpn_head/")) rpn += ms;
    total += ms;
  }
  console.log(`onnxruntime-node ${ortVersion()}, ${model}, ` +
              `${threads} threads, mean of ${runs} runs after ${warmup} warm-ups (ms per run)`);
  for (const [op, ms] of Object.entries(byOp).sort((a, b) => b[1] - a[1]))
    console.log(`${op.padEnd(16)} ${ms.toFixed(2)}`);
  console.log(`${"Conv (RPN head)".padEnd(16)} ${rpn.toFixed(2)}`);
  console.log(`${"Conv (others)".padEnd(16)} ${((byOp.Conv || 0) - rpn).toFixed(2)}`);
  console.log(`${"all nodes".padEnd(16)} ${total.toFixed(2)}`);
}

main().catch((e) => {
  console.error(`ort_profile.js: ${e.message}`);
  process.exit(1);
});
