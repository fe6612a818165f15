// The ONNX Runtime set-up both peer scripts use: CPU EP, all graph optimisations, `threads`
// intra-op threads, sequential execution; `extra` adds session options (e.g. profiling).
"use strict";
const path = require("path");
const ort = require("onnxruntime-node");

function createSession(model, threads, extra = {}) {
  return ort.InferenceSession.create(model, {
    executionProviders: ["cpu"],
    graphOptimizationLevel: "all",
    intraOpNumThreads: Number(threads),
    interOpNumThreads: 1,
    executionMode: "sequential",
    ...extra,
  });
}

function ortVersion() {
  return require(path.join(path.dirname(require.resolve("onnxruntime-node")), "..", "package.json")).version;
}

module.exports = { ort, createSession, ortVersion };
