// mopt.bench: the latency of a graph with `mopt bench`'s semantics (TFLite benchmark_model: warm-up
// runs, then at least `runs` timed runs and at least min_secs, never past max_secs), on random
// inputs, and optionally a separate profiled pass per node. Returns the keys of `mopt bench
// --json`.
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <random>
#include <tuple>

#include "common.h"
#include "core/exec/model_state.h"
#include "mopt/error.h"
#include "mopt/session.h"

namespace mopt::python {

namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

struct Stats {
  double min = 0, max = 0, mean = 0, median = 0, p90 = 0, p99 = 0, std = 0;
};

Stats stats_of(std::vector<double> v) {
  Stats s;
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  auto pct = [&](double p) {
    const double pos = p * static_cast<double>(v.size() - 1);
    const size_t lo = static_cast<size_t>(pos);
    const size_t hi = std::min(lo + 1, v.size() - 1);
    return v[lo] + (v[hi] - v[lo]) * (pos - static_cast<double>(lo));
  };
  s.min = v.front();
  s.max = v.back();
  double sum = 0;
  for (double x : v) sum += x;
  s.mean = sum / static_cast<double>(v.size());
  double var = 0;
  for (double x : v) var += (x - s.mean) * (x - s.mean);
  s.std = v.size() > 1 ? std::sqrt(var / static_cast<double>(v.size() - 1)) : 0;
  s.median = pct(0.5);
  s.p90 = pct(0.9);
  s.p99 = pct(0.99);
  return s;
}

struct BenchArgs {
  int threads = 0, spin_us = kDefaultSpinMicroseconds, warmup = 1, runs = 50, per_op_runs = 5;
  double warmup_min_secs = 0.5, min_secs = 1.0, max_secs = 150.0;
  uint32_t seed = 0;
  bool per_op = false;
};

py::dict bench(const PyModel& pm, const BenchArgs& o) {
  const Model& model = *pm.model;
  SessionOptions so;
  so.num_threads = o.threads;
  so.spin_us = o.spin_us;
  auto t0 = Clock::now();
  Session session(pm.model, so);
  const double session_ms = ms_since(t0);
  std::mt19937 rng(o.seed);
  std::uniform_real_distribution<float> dist(-1.f, 1.f);
  for (const auto& in : model.info().inputs) {
    float* dst = session.input_data(in.name);
    const int64_t count = session.input(in.name).num_elements();
    for (int64_t i = 0; i < count; ++i) dst[i] = dist(rng);
  }
  std::vector<double> times;
  double first_ms = 0;
  int warm = 0;
  const ModelState& st = model_state(model);
  const size_t num_nodes = st.graph.nodes.size();
  std::vector<double> node_ms(num_nodes, 0);
  std::vector<NodeProfile> profile, last;
  {
    py::gil_scoped_release release;
    t0 = Clock::now();
    session.run();
    first_ms = ms_since(t0);
    const auto warm_start = Clock::now();
    while (warm < o.warmup || ms_since(warm_start) < o.warmup_min_secs * 1000) {
      session.run();
      ++warm;
      if (o.max_secs > 0 && ms_since(warm_start) > o.max_secs * 1000) break;
    }
    const auto bench_start = Clock::now();
    while (static_cast<int>(times.size()) < o.runs || ms_since(bench_start) < o.min_secs * 1000) {
      const auto t = Clock::now();
      session.run();
      times.push_back(ms_since(t));
      if (o.max_secs > 0 && ms_since(bench_start) > o.max_secs * 1000) break;
    }
    if (o.per_op) {
      const int runs = std::max(1, o.per_op_runs);
      for (int r = 0; r < runs; ++r) {
        session.run(&profile);
        for (size_t i = 0; i < num_nodes && i < profile.size(); ++i)
          node_ms[i] += profile[i].ms / runs;
        last = profile;
      }
    }
  }
  const Stats s = stats_of(times);
  double total_flops = 0;
  for (double f : st.node_flops) total_flops += f;
  const int threads = o.threads > 0 ? o.threads : omp_get_max_threads();
  py::dict j;
  j["model"] = pm.path;
  j["kernels"] = kernels::isa_name(st.config.isa);
  j["winograd"] = st.config.winograd && !st.config.reference;
  j["threads"] = threads;
  j["session_ms"] = session_ms;
  j["first_run_ms"] = first_ms;
  j["warmup_runs"] = warm;
  j["runs"] = times.size();
  j["times_ms"] = times;
  py::dict lat;
  lat["min"] = s.min;
  lat["median"] = s.median;
  lat["mean"] = s.mean;
  lat["p90"] = s.p90;
  lat["p99"] = s.p99;
  lat["max"] = s.max;
  lat["std"] = s.std;
  j["latency_ms"] = lat;
  j["gflops_per_run"] = total_flops / 1e9;
  j["gflops_per_s"] = s.median > 0 ? total_flops / 1e6 / s.median : 0.0;
  j["arena_bytes"] = model.arena_bytes();
  if (o.per_op) {
    py::list nodes;
    std::map<std::string, std::tuple<int, double, double>> by_op;
    double total = 0;
    for (double x : node_ms) total += x;
    for (size_t i = 0; i < last.size(); ++i) {
      const auto& p = last[i];
      py::dict d;
      d["index"] = i;
      d["name"] = p.name;
      d["op"] = p.op;
      d["shape"] = p.output_shape;
      d["mean_ms"] = node_ms[i];
      d["percent"] = total > 0 ? 100 * node_ms[i] / total : 0.0;
      d["gflops"] = p.flops / 1e9;
      d["bytes"] = p.bytes;
      nodes.append(d);
      auto& [count, ms, flops] = by_op[p.op];
      count++;
      ms += node_ms[i];
      flops += p.flops;
    }
    std::vector<std::pair<std::string, std::tuple<int, double, double>>> ops(by_op.begin(),
                                                                             by_op.end());
    std::sort(ops.begin(), ops.end(),
              [](auto& a, auto& b) { return std::get<1>(a.second) > std::get<1>(b.second); });
    py::list summary;
    for (const auto& [op, v] : ops) {
      py::dict d;
      d["op"] = op;
      d["count"] = std::get<0>(v);
      d["total_ms"] = std::get<1>(v);
      d["gflops"] = std::get<2>(v) / 1e9;
      summary.append(d);
    }
    j["per_op"] = nodes;
    j["per_op_summary"] = summary;
    j["profiled_total_ms"] = total;
  }
  return j;
}

}  // namespace

void bind_bench(py::module_& m) {
  m.def(
      "_bench",
      [](const PyModel& pm, py::kwargs kwargs) {
        BenchArgs o;
        auto take = [&](const char* key, auto& out) {
          if (!kwargs.contains(key)) return;
          py::object v = kwargs[key];
          PyDict_DelItemString(kwargs.ptr(), key);
          try {
            out = v.cast<std::remove_reference_t<decltype(out)>>();
          } catch (const py::cast_error&) {
            type_error(std::string("bench: ") + key + " has the wrong type (" +
                       py::str(py::type::of(v).attr("__name__")).cast<std::string>() + ")");
          }
        };
        take("threads", o.threads);
        take("spin_us", o.spin_us);
        take("warmup", o.warmup);
        take("warmup_min_secs", o.warmup_min_secs);
        take("runs", o.runs);
        take("min_secs", o.min_secs);
        take("max_secs", o.max_secs);
        take("seed", o.seed);
        take("per_op", o.per_op);
        take("per_op_runs", o.per_op_runs);
        for (auto item : kwargs)
          type_error("bench() got an unexpected keyword argument '" +
                     py::str(item.first).cast<std::string>() + "'");
        if (o.runs < 1) value_error("bench: runs must be at least 1");
        if (o.threads < 0) value_error("bench: threads must be >= 0 (0 = every core)");
        return bench(pm, o);
      },
      py::arg("model"));
}

}  // namespace mopt::python
