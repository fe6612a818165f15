// mopt.evaluate, mopt.merge (through eval_job.h, the code of `mopt eval`) and mopt.synth.
#include <map>
#include <set>
#include <string>

#include "common.h"
#include "eval/eval_job.h"
#include "mopt/error.h"
#include "synth/synth.h"
#include "synth/synth_lidar.h"
#include "util/atomic_file.h"

namespace mopt::python {

namespace {

std::string type_name(py::handle v) {
  return py::str(py::type::of(v).attr("__name__")).cast<std::string>();
}

// Typed keyword options: each get_* removes the key it reads, so what remains is unknown.
class Options {
 public:
  Options(const char* fn, py::kwargs kwargs) : fn_(fn), kwargs_(std::move(kwargs)) {}

  template <typename T>
  void get(const char* key, T& out) {
    if (!kwargs_.contains(key)) return;
    py::object v = kwargs_[key];
    PyDict_DelItemString(kwargs_.ptr(), key);
    if (v.is_none()) return;
    if constexpr (std::is_same_v<T, bool>) {
      if (!py::isinstance<py::bool_>(v)) wrong(key, v, "a bool");
    } else if constexpr (std::is_integral_v<T>) {
      if (py::isinstance<py::bool_>(v) || !py::isinstance<py::int_>(v)) wrong(key, v, "an int");
    } else if constexpr (std::is_floating_point_v<T>) {
      if (py::isinstance<py::bool_>(v) ||
          !(py::isinstance<py::int_>(v) || py::isinstance<py::float_>(v)))
        wrong(key, v, "a number");
    } else {
      if (!py::isinstance<py::str>(v) && !py::hasattr(v, "__fspath__"))
        wrong(key, v, "a str or path");
      v = py::str(py::module_::import("os").attr("fspath")(v));
    }
    out = v.cast<T>();
  }
  // A str or a list of str, joined by commas (--sequences).
  void get_list(const char* key, std::string& out) {
    if (!kwargs_.contains(key)) return;
    py::object v = kwargs_[key];
    PyDict_DelItemString(kwargs_.ptr(), key);
    if (v.is_none()) return;
    if (py::isinstance<py::str>(v)) {
      out = v.cast<std::string>();
      return;
    }
    out.clear();
    for (py::handle e : v) {
      if (!py::isinstance<py::str>(e)) wrong(key, v, "a str or a list of str");
      out += (out.empty() ? "" : ",") + e.cast<std::string>();
    }
  }
  void finish() {
    for (auto item : kwargs_)
      type_error(std::string(fn_) + "() got an unexpected keyword argument '" +
                 py::str(item.first).cast<std::string>() + "'");
  }

 private:
  [[noreturn]] void wrong(const char* key, py::handle v, const char* what) {
    type_error(std::string(fn_) + ": " + key + " must be " + what + ", not " + type_name(v));
  }
  const char* fn_;
  py::kwargs kwargs_;
};

std::string path_arg(const char* fn, const char* name, const py::object& v) {
  if (!py::isinstance<py::str>(v) && !py::hasattr(v, "__fspath__"))
    type_error(std::string(fn) + ": " + name + " must be a str or path, not " + type_name(v));
  return py::str(py::module_::import("os").attr("fspath")(v));
}

// Runs `job` without the GIL; the notes it reports are printed to sys.stderr afterwards when
// `verbose` (like `mopt eval` does), else dropped.
template <typename Job>
eval::EvalReport run_job(Job&& job, bool verbose) {
  std::vector<std::string> notes;
  eval::EvalReport report;
  {
    py::gil_scoped_release release;
    report = job([&](const std::string& line) { notes.push_back(line); });
  }
  if (verbose) {
    py::object err = py::module_::import("sys").attr("stderr");
    for (const auto& n : notes) err.attr("write")("mopt eval: " + n + "\n");
  }
  return report;
}

py::dict stats_dict(const synth::SynthStats& st) {
  py::dict d;
  d["sequences"] = st.sequences;
  d["frames"] = st.frames;
  d["render_seconds"] = st.render_seconds;
  d["total_seconds"] = st.total_seconds;
  d["cpu_seconds"] = st.cpu_seconds;
  return d;
}

py::dict stats_dict(const synth::LidarSynthStats& st) {
  py::dict d;
  d["sequences"] = st.sequences;
  d["scans"] = st.scans;
  d["points"] = st.points;
  d["cast_seconds"] = st.cast_seconds;
  d["total_seconds"] = st.total_seconds;
  d["cpu_seconds"] = st.cpu_seconds;
  d["threads"] = st.threads;
  return d;
}

}  // namespace

void bind_tools(py::module_& m) {
  m.def(
      "_evaluate",
      [](const py::object& gt, const py::object& pred, py::kwargs kwargs) {
        eval::EvalArgs a;
        a.gt = path_arg("evaluate", "gt", gt);
        a.pred = path_arg("evaluate", "pred", pred);
        a.quiet = false;
        Options o("evaluate", std::move(kwargs));
        bool vpq = true, per_class = true, verbose = false;
        std::string json_path, partial_path;
        o.get("gt_format", a.gt_format);
        o.get("pred_format", a.pred_format);
        o.get("classes", a.classes);
        o.get("label_map", a.label_map);
        o.get("camera", a.camera);
        o.get("missing", a.missing);
        o.get("absent_as_zero", a.absent_as_zero);
        o.get("iou_threshold", a.iou);
        o.get("iou_inclusive", a.iou_inclusive);
        o.get("ids", a.ids);
        o.get("mots_rules", a.mots_rules);
        o.get("vpq", vpq);
        o.get("vpq_stride", a.vpq_stride);
        o.get("lstq_min_points", a.lstq_min_points);
        o.get("min_points", a.min_points);
        o.get_list("sequences", a.sequences);
        o.get("threads", a.threads);
        o.get("json", json_path);
        o.get("partial", partial_path);
        o.get("per_class", per_class);
        o.get("verbose", verbose);
        o.finish();
        a.no_vpq = !vpq;
        a.no_per_class = !per_class;
        if (a.threads < 0) value_error("evaluate: threads must be >= 0 (0 = every core)");
        const eval::EvalReport r = run_job(
            [&](const std::function<void(const std::string&)>& note) {
              return eval::evaluate(a, note);
            },
            verbose);
        if (!partial_path.empty()) util::write_file_atomic(partial_path, r.partial);
        if (!json_path.empty()) util::write_file_atomic(json_path, r.json);
        return py::make_tuple(py::str(r.json), py::str(r.table), py::str(r.partial));
      },
      py::arg("gt"), py::arg("pred"));

  m.def(
      "_merge",
      [](const std::vector<std::pair<std::string, std::string>>& parts, bool per_class) {
        const eval::EvalReport r = run_job(
            [&](const std::function<void(const std::string&)>&) {
              return eval::merge(parts, per_class);
            },
            false);
        return py::make_tuple(py::str(r.json), py::str(r.table), py::str(r.partial));
      },
      py::arg("parts"), py::arg("per_class") = true);

  m.def(
      "synth",
      [](const py::object& out_obj, bool lidar, py::kwargs kwargs) {
        const std::string out = path_arg("synth", "out", out_obj);
        Options o("synth", std::move(kwargs));
        if (lidar) {
          synth::LidarSynthOptions lo;
          o.get("sequences", lo.sequences);
          o.get("frames", lo.frames);
          o.get("seed", lo.seed);
          o.finish();
          synth::validate_lidar_options(lo);
          synth::LidarSynthStats st;
          {
            py::gil_scoped_release release;
            st = synth::write_lidar_dataset(out, lo);
          }
          return stats_dict(st);
        }
        synth::SynthOptions so;
        std::string size = "1242x375";
        bool ego_motion = true;
        o.get("sequences", so.sequences);
        o.get("frames", so.frames);
        o.get("seed", so.seed);
        o.get("size", size);
        o.get("png", so.png);
        o.get("ego_motion", ego_motion);
        o.finish();
        const cv::Size sz = synth::parse_size(size);
        so.width = sz.width;
        so.height = sz.height;
        so.ego_motion = ego_motion;
        synth::validate_options(so);
        synth::SynthStats st;
        {
          py::gil_scoped_release release;
          st = synth::write_synthetic_dataset(out, so);
        }
        return stats_dict(st);
      },
      py::arg("out"), py::arg("lidar") = false,
      "Writes procedural driving sequences, as `mopt synth` does (docs/synth.md): camera "
      "sequences in the Virtual KITTI 2 layout (options sequences=1, frames=50, seed=0, "
      "size='1242x375' (WIDTHxHEIGHT), png=False (lossless rgb instead of JPEG quality 95), "
      "ego_motion=True), or with lidar=True 64-beam scans in the SemanticKITTI layout "
      "(sequences, frames, seed). The same seed gives the same bytes. Returns the statistics "
      "`mopt synth` prints, as a dict.");
}

}  // namespace mopt::python
