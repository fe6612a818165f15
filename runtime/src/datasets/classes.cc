#include "datasets/classes.h"

#include <algorithm>
#include <cctype>
#include <fstream>
#include <nlohmann/json.hpp>

#include "mopt/error.h"
#include "util/text.h"

namespace mopt::datasets {

namespace {

ClassInfo C(int id, const char* name, bool thing, int r, int g, int b) {
  ClassInfo c;
  c.id = id;
  c.name = name;
  c.is_thing = thing;
  c.rgb = {static_cast<uint8_t>(r), static_cast<uint8_t>(g), static_cast<uint8_t>(b)};
  return c;
}

}  // namespace

ClassSet::ClassSet(std::string name, std::vector<ClassInfo> classes, const std::string& origin)
    : name_(std::move(name)), classes_(std::move(classes)) {
  if (classes_.empty()) throw Error(origin + ": no classes defined");
  if (classes_.size() > 255) throw Error(origin + ": more than 255 classes (255 is void)");
  std::sort(classes_.begin(), classes_.end(),
            [](const ClassInfo& a, const ClassInfo& b) { return a.id < b.id; });
  for (size_t i = 0; i < classes_.size(); ++i) {
    if (classes_[i].id != static_cast<int>(i))
      throw Error(origin + ": class ids must be 0.." + std::to_string(classes_.size() - 1) +
                  " without gaps; id " + std::to_string(i) + " is missing or repeated");
    for (size_t j = 0; j < i; ++j)
      if (util::lower_ascii(classes_[j].name) == util::lower_ascii(classes_[i].name))
        throw Error(origin + ": class name '" + classes_[i].name + "' appears twice");
  }
}

int ClassSet::num_things() const {
  return static_cast<int>(std::count_if(classes_.begin(), classes_.end(),
                                        [](const ClassInfo& c) { return c.is_thing; }));
}

int ClassSet::find(const std::string& name) const {
  const std::string key = util::lower_ascii(name);
  for (const auto& c : classes_)
    if (util::lower_ascii(c.name) == key) return c.id;
  return -1;
}

ClassSet ClassSet::builtin(const std::string& name) {
  if (name == "vkitti2") {
    // Project convention: 11 stuff then 3 things; colours from Virtual KITTI 2 colors.txt.
    return ClassSet(
        name, {C(0, "Terrain", false, 210, 0, 200), C(1, "Sky", false, 90, 200, 255),
               C(2, "Tree", false, 0, 199, 0), C(3, "Vegetation", false, 90, 240, 0),
               C(4, "Building", false, 140, 140, 140), C(5, "Road", false, 100, 60, 100),
               C(6, "GuardRail", false, 250, 100, 255), C(7, "TrafficSign", false, 255, 255, 0),
               C(8, "TrafficLight", false, 200, 200, 0), C(9, "Pole", false, 255, 130, 0),
               C(10, "Misc", false, 80, 80, 80), C(11, "Truck", true, 160, 60, 60),
               C(12, "Car", true, 255, 127, 80), C(13, "Van", true, 0, 139, 139)});
  }
  if (name == "kitti-mots") {
    // Ids follow KITTI-MOTS (1 car, 2 pedestrian); 0 is the background, scored as a stuff class.
    return ClassSet(name, {C(0, "background", false, 0, 0, 0), C(1, "car", true, 0, 0, 142),
                           C(2, "pedestrian", true, 220, 20, 60)});
  }
  if (name == "semantickitti") {
    // MOPT ordering (Panoptic-Tracking semantic-kitti-ours.yaml): stuff first, then things.
    return ClassSet(name,
                    {C(0, "road", false, 255, 0, 255), C(1, "parking", false, 255, 150, 255),
                     C(2, "sidewalk", false, 75, 0, 75), C(3, "other-ground", false, 175, 0, 75),
                     C(4, "building", false, 255, 200, 0), C(5, "fence", false, 255, 120, 50),
                     C(6, "vegetation", false, 0, 175, 0), C(7, "trunk", false, 135, 60, 0),
                     C(8, "terrain", false, 150, 240, 80), C(9, "pole", false, 255, 240, 150),
                     C(10, "traffic-sign", false, 255, 0, 0), C(11, "car", true, 100, 150, 245),
                     C(12, "bicycle", true, 100, 230, 245), C(13, "motorcycle", true, 30, 60, 150),
                     C(14, "truck", true, 80, 30, 180), C(15, "other-vehicle", true, 0, 0, 255),
                     C(16, "person", true, 255, 30, 30), C(17, "bicyclist", true, 255, 40, 200),
                     C(18, "motorcyclist", true, 150, 30, 90)});
  }
  if (name == "cityscapes" || name == "kitti-step") {
    // Cityscapes train ids and colours; KITTI-STEP tracks only person and car.
    const bool step = name == "kitti-step";
    return ClassSet(
        name, {C(0, "road", false, 128, 64, 128), C(1, "sidewalk", false, 244, 35, 232),
               C(2, "building", false, 70, 70, 70), C(3, "wall", false, 102, 102, 156),
               C(4, "fence", false, 190, 153, 153), C(5, "pole", false, 153, 153, 153),
               C(6, "traffic light", false, 250, 170, 30), C(7, "traffic sign", false, 220, 220, 0),
               C(8, "vegetation", false, 107, 142, 35), C(9, "terrain", false, 152, 251, 152),
               C(10, "sky", false, 70, 130, 180), C(11, "person", true, 220, 20, 60),
               C(12, "rider", !step, 255, 0, 0), C(13, "car", true, 0, 0, 142),
               C(14, "truck", !step, 0, 0, 70), C(15, "bus", !step, 0, 60, 100),
               C(16, "train", !step, 0, 80, 100), C(17, "motorcycle", !step, 0, 0, 230),
               C(18, "bicycle", !step, 119, 11, 32)});
  }
  throw Error("unknown built-in class set '" + name +
              "' (vkitti2, kitti-mots, semantickitti, cityscapes, kitti-step)");
}

ClassSet ClassSet::load_json(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(path + ": cannot open class definition file");
  nlohmann::json j;
  try {
    in >> j;
  } catch (const nlohmann::json::exception& e) {
    throw Error(path + ": not valid JSON: " + e.what());
  }
  try {
    std::vector<ClassInfo> classes;
    const auto& list = j.at("classes");
    if (!list.is_array()) throw Error(path + ": 'classes' must be an array");
    for (const auto& e : list) {
      ClassInfo c;
      c.id = e.at("id").get<int>();
      c.name = e.at("name").get<std::string>();
      c.is_thing = e.value("thing", false);
      if (e.contains("color")) {
        auto rgb = e.at("color").get<std::vector<int>>();
        if (rgb.size() != 3) throw Error(path + ": class '" + c.name + "': color needs 3 values");
        for (int k = 0; k < 3; ++k) {
          if (rgb[k] < 0 || rgb[k] > 255)
            throw Error(path + ": class '" + c.name + "': color values must be 0..255");
          c.rgb[k] = static_cast<uint8_t>(rgb[k]);
        }
      }
      classes.push_back(c);
    }
    return ClassSet(j.value("name", path), std::move(classes), path);
  } catch (const nlohmann::json::exception& e) {
    throw Error(path + ": bad class definition: " + e.what());
  }
}

ClassSet ClassSet::from_spec(const std::string& spec) {
  if (spec == "vkitti2" || spec == "kitti-mots" || spec == "semantickitti" ||
      spec == "cityscapes" || spec == "kitti-step")
    return builtin(spec);
  return load_json(spec);
}

}  // namespace mopt::datasets
