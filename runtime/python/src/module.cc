// The extension module mopt._mopt: the C++ runtime for Python (docs/python.md). The package
// runtime/python/mopt/__init__.py re-exports it and adds the parts written in Python.
#include <malloc.h>

#include <cstdlib>
#include <cstring>

#include "common.h"
#include "mopt/error.h"
#include "mopt_version.h"

namespace mopt::python {

void type_error(const std::string& message) { throw py::type_error(message); }
void value_error(const std::string& message) { throw py::value_error(message); }

std::string dtype_str(const py::array& a) { return py::str(a.dtype()).cast<std::string>(); }

std::string shape_str(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

py::object to_python(const nlohmann::json& j) {
  switch (j.type()) {
    case nlohmann::json::value_t::null:
      return py::none();
    case nlohmann::json::value_t::boolean:
      return py::bool_(j.get<bool>());
    case nlohmann::json::value_t::number_integer:
      return py::int_(j.get<int64_t>());
    case nlohmann::json::value_t::number_unsigned:
      return py::int_(j.get<uint64_t>());
    case nlohmann::json::value_t::number_float:
      return py::float_(j.get<double>());
    case nlohmann::json::value_t::string:
      return py::str(j.get_ref<const std::string&>());
    case nlohmann::json::value_t::array: {
      py::list l;
      for (const auto& e : j) l.append(to_python(e));
      return std::move(l);
    }
    case nlohmann::json::value_t::object: {
      py::dict d;
      for (auto it = j.begin(); it != j.end(); ++it) d[py::str(it.key())] = to_python(it.value());
      return std::move(d);
    }
    default:
      return py::none();
  }
}

Busy::Busy(std::mutex& m, const char* what) : lock_(m, std::try_to_lock) {
  if (!lock_.owns_lock())
    throw std::runtime_error(std::string(what) +
                             " is running on another thread: a Session or Pipeline runs one call "
                             "at a time (give each thread its own; they can share the Model)");
}

}  // namespace mopt::python

PYBIND11_MODULE(_mopt, m) {
  namespace py = pybind11;
  using namespace mopt::python;
  m.doc() =
      "mopt: Multi-Object Panoptic Tracking (PanopticTrackNet) on the CPU. The C++ runtime's "
      "Model, Session and Pipeline, the evaluator, the synthetic data generator and the "
      "benchmark, with NumPy arrays in and out (docs/python.md).";
  // glibc returns freed blocks above 128 KB (mmap) and a free heap top (trim) to the kernel in a
  // Python process, so every frame's image-sized buffers came back as fresh pages: 0.3 ms of page
  // faults a 1242x375 frame, 2 % of the tiny model's step (`mopt eval` sets the same for its
  // reads). Keep blocks up to 32 MB in the heap and 128 MB of free top; MOPT_KEEP_MALLOC=1 leaves
  // glibc's settings alone.
  const char* keep = std::getenv("MOPT_KEEP_MALLOC");
  if (!keep || std::string(keep) != "1") {
    mallopt(M_MMAP_THRESHOLD, 32 << 20);
    mallopt(M_TRIM_THRESHOLD, 128 << 20);
  }
  m.attr("__version__") = MOPT_VERSION;
  m.attr("git_revision") = MOPT_GIT_REVISION;
  m.attr("compiler") = MOPT_COMPILER;
  m.attr("VOID_CLASS") = static_cast<int>(mopt::kVoidClass);
  m.attr("DEFAULT_SPIN_US") = mopt::kDefaultSpinMicroseconds;
  // mopt::Error -> mopt.Error (a RuntimeError) with the C++ message, which names the file, node
  // or frame.
  static py::exception<mopt::Error> error(m, "Error", PyExc_RuntimeError);
  error.attr("__doc__") =
      "The error of the mopt runtime (a RuntimeError): its message names the file, node, tensor or "
      "frame and what is wrong.";
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const mopt::Error& e) {
      error(e.what());
    } catch (const cv::Exception& e) {
      error(e.what());
    }
  });
  // The types as help() and the signatures name them: mopt.Model, not mopt._mopt.Model.
  m.attr("__name__") = "mopt";
  bind_model(m);
  bind_pipeline(m);
  bind_tools(m);
  bind_bench(m);
  bind_sources(m);
  m.attr("__name__") = "mopt._mopt";
}
