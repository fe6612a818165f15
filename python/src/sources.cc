// The inputs of `mopt run` for mopt.run (python/mopt/__init__.py): frame sources (image folder,
// image, video, Virtual KITTI 2 scene, folder of sequences), LiDAR scan sequences, and the names
// of the files `mopt run` writes.
//
// TODO(runner): once the public mopt::Runner (mopt/run.h) lands, bind it instead and let mopt.run
// write every output of `mopt run` (overlays, KITTI-MOTS, videos) through it.
#include "common.h"
#include "io/frame_source.h"
#include "io/scan_source.h"
#include "io/writers.h"
#include "mopt/error.h"
#include "run_outputs.h"

namespace mopt::python {

namespace {

struct PySource {
  std::unique_ptr<io::FrameSource> source;
  std::string path;
};

}  // namespace

void bind_sources(py::module_& m) {
  py::class_<PySource, std::shared_ptr<PySource>>(m, "_FrameSource")
      .def_property_readonly(
          "kind",
          [](const PySource& s) { return std::string(io::source_kind_name(s.source->kind())); })
      .def_property_readonly(
          "is_video", [](const PySource& s) { return s.source->kind() == io::SourceKind::Video; })
      .def_property_readonly(
          "is_vkitti2",
          [](const PySource& s) { return s.source->kind() == io::SourceKind::Vkitti2Scene; })
      .def_property_readonly("size", [](const PySource& s) { return s.source->size(); })
      .def_property_readonly("sequence", [](const PySource& s) { return s.source->sequence(); })
      .def_property_readonly("fps", [](const PySource& s) { return s.source->fps(); })
      // (index, number, name, BGR image or None, error) or None at the end.
      .def("next", [](PySource& s) -> py::object {
        io::SourceFrame f;
        bool more;
        {
          py::gil_scoped_release release;
          more = s.source->next(f);
        }
        if (!more) return py::none();
        py::object image = f.error.empty() ? py::object(mat_array<uint8_t>(f.bgr)) : py::none();
        return py::make_tuple(f.index, f.number, f.name, image, f.error);
      });

  m.def(
      "_open_source",
      [](const std::string& path, int camera) {
        auto s = std::make_shared<PySource>();
        s->path = path;
        s->source = io::open_source(path, camera);
        return s;
      },
      py::arg("path"), py::arg("camera") = 0);
  m.def(
      "_list_sequences",
      [](const std::string& path, int camera) {
        py::list l;
        for (const auto& s : io::list_sequences(path, camera))
          l.append(py::make_tuple(s.name, s.path));
        return l;
      },
      py::arg("path"), py::arg("camera") = 0);
  m.def("_is_scan_input", &io::is_scan_input, py::arg("path"));
  m.def(
      "_list_scan_sequences",
      [](const std::string& path) {
        py::list l;
        for (const auto& s : io::list_scan_sequences(path)) {
          py::list scans;
          for (const auto& r : s.scans) scans.append(py::make_tuple(r.number, r.path, r.error));
          l.append(py::make_tuple(s.name, s.dir, scans));
        }
        return l;
      },
      py::arg("path"));
  m.def(
      "read_scan",
      [](const std::string& path) {
        std::vector<float> points;
        std::string error;
        {
          py::gil_scoped_release release;
          error = io::read_scan(path, points);
        }
        if (!error.empty()) throw Error(error);
        const py::ssize_t n = static_cast<py::ssize_t>(points.size() / 4);
        py::array_t<float> a = vector_array(std::move(points));
        return a.attr("reshape")(n, 4);
      },
      py::arg("path"),
      "Reads a KITTI velodyne .bin scan as `mopt run` does into an N x 4 float32 array (x, y, "
      "z, remission). Raises mopt.Error naming the file for a size that is not a multiple of 16 "
      "bytes, no points, too many points or a non-finite coordinate.");
  m.def("_output_stem", &tools::output_stem, py::arg("vkitti2"), py::arg("video"),
        py::arg("source_stem"), py::arg("number"));
  m.def(
      "_write_file",
      [](const std::string& path, const py::bytes& data) {
        const std::string b = data;
        io::write_file_atomic(path, b);
      },
      py::arg("path"), py::arg("data"));
}

}  // namespace mopt::python
