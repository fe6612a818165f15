// Class definitions for evaluation: names, thing/stuff split, ids and colours.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace mopt::datasets {

struct ClassInfo {
  int id = 0;  // 0..size()-1; 255 is void and never a class
  std::string name;
  bool is_thing = false;
  std::array<uint8_t, 3> rgb{0, 0, 0};  // colour for overlays and colour-coded ground truth
};

// A contiguous list of classes with ids 0..N-1 (N <= 255).
class ClassSet {
 public:
  ClassSet() = default;
  // Throws mopt::Error when ids are not 0..N-1, N > 255 or a name repeats. `origin` names the
  // source.
  ClassSet(std::string name, std::vector<ClassInfo> classes, const std::string& origin = "classes");

  // Built-ins: "vkitti2" (11 stuff + Truck, Car, Van), "kitti-mots" (background, car, pedestrian),
  // "semantickitti" (MOPT ordering: 11 stuff then 8 things), "cityscapes" (the 19 train ids;
  // person, rider, car, truck, bus, train, motorcycle, bicycle are things), "kitti-step" (the same
  // ids; person and car are the things, as KITTI-STEP tracks only those).
  static ClassSet builtin(const std::string& name);
  // A JSON file: {"name": "...", "classes": [{"id": 0, "name": "Road", "thing": false, "color":
  // [r,g,b]}]}.
  static ClassSet load_json(const std::string& path);
  // A built-in name, or else a JSON file path.
  static ClassSet from_spec(const std::string& spec);

  const std::string& name() const { return name_; }
  int size() const { return static_cast<int>(classes_.size()); }
  const ClassInfo& operator[](int id) const { return classes_[id]; }
  const std::vector<ClassInfo>& all() const { return classes_; }
  bool is_thing(int id) const { return classes_[id].is_thing; }
  int num_things() const;
  // Case-insensitive lookup; -1 when absent.
  int find(const std::string& name) const;

 private:
  std::string name_;
  std::vector<ClassInfo> classes_;
};

}  // namespace mopt::datasets
