// ONNX Runtime (CPU EP, all graph optimisations) on one input, for benchmarks/peers/peers.py.
//   node ort_bench.js MODEL.onnx INPUT.npy THREADS WARMUP RUNS [OUT.npy]
// INPUT.npy is mopt's NHWC float32 image; it is transposed to the ONNX graph's NCHW. Prints one JSON
// line: {"version", "times_ms": [...]}; OUT.npy gets the first output (semantic_logits, NCHW).
"use strict";
const fs = require("fs");
const { ort, createSession, ortVersion } = require("./ort_session");

function readNpy(file) {
  const buf = fs.readFileSync(file);
  if (buf.toString("latin1", 1, 6) !== "NUMPY") throw new Error(`${file}: not a .npy file`);
  const major = buf[6];
  const hlen = major === 1 ? buf.readUInt16LE(8) : buf.readUInt32LE(8);
  const start = major === 1 ? 10 : 12;
  const header = buf.toString("latin1", start, start + hlen);
  if (!header.includes("'<f4'")) throw new Error(`${file}: expected float32 (<f4), header ${header}`);
  const shape = header.match(/\(([^)]*)\)/)[1].split(",").filter((s) => s.trim()).map(Number);
  const data = new Float32Array(buf.buffer.slice(buf.byteOffset + start + hlen, buf.byteOffset + buf.length));
  return { shape, data };
}

function writeNpy(file, shape, data) {
  let header = `{'descr': '<f4', 'fortran_order': False, 'shape': (${shape.join(", ")}${shape.length === 1 ? "," : ""}), }`;
  while ((10 + header.length + 1) % 64 !== 0) header += " ";
  header += "\n";
  const head = Buffer.alloc(10);
  head.write("\x93NUMPY", 0, "latin1");
  head[6] = 1;
  head[7] = 0;
  head.writeUInt16LE(header.length, 8);
  fs.writeFileSync(file + ".tmp", Buffer.concat([head, Buffer.from(header, "latin1"), Buffer.from(data.buffer)]));
  fs.renameSync(file + ".tmp", file);
}

async function main() {
  const [model, input, threads, warmup, runs, out] = process.argv.slice(2);
  const x = readNpy(input);
  const [n, h, w, c] = x.shape;
  const nchw = new Float32Array(x.data.length);
  for (let y = 0; y < h; ++y)
    for (let xx = 0; xx < w; ++xx)
      for (let k = 0; k < c; ++k) nchw[(k * h + y) * w + xx] = x.data[(y * w + xx) * c + k];
  const session = await createSession(model, threads);
  const feeds = { [session.inputNames[0]]: new ort.Tensor("float32", nchw, [n, c, h, w]) };
  let result;
  for (let i = 0; i < Number(warmup); ++i) result = await session.run(feeds);
  const times = [];
  for (let i = 0; i < Number(runs); ++i) {
    const t = process.hrtime.bigint();
    result = await session.run(feeds);
    times.push(Number(process.hrtime.bigint() - t) / 1e6);
  }
  if (out) {
    const y = result[session.outputNames[0]];
    writeNpy(out, y.dims, y.data);
  }
  console.log(JSON.stringify({ version: ortVersion(), times_ms: times }));
}

main().catch((e) => {
  console.error(`ort_bench.js: ${e.message}`);
  process.exit(1);
});
