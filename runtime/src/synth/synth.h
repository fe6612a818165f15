// Procedural driving sequences in the Virtual KITTI 2 layout (`mopt synth`): a cross-street scene
// seen from a (possibly moving) ego camera, with cars, vans and trucks crossing at several depths.
// Everything is deterministic for a given seed: the generator uses std::mt19937_64 (whose output
// the standard fixes) and its own uniform/normal transforms, never std:: distributions.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace mopt::synth {

// The project's Virtual KITTI 2 classes: 11 stuff, then 3 things. 255 = void (Undefined).
enum ClassId : uint8_t {
  kTerrain = 0,
  kSky,
  kTree,
  kVegetation,
  kBuilding,
  kRoad,
  kGuardRail,
  kTrafficSign,
  kTrafficLight,
  kPole,
  kMisc,
  kTruck,
  kCar,
  kVan,
};
constexpr int kNumClasses = 14;
constexpr int kNumStuffClasses = 11;

struct ClassInfo {
  const char* name;  // as in VKITTI2's colors.txt
  uint8_t r, g, b;   // colour in classSegmentation PNGs (RGB order)
};
// Indexed by ClassId. Undefined (void) is {0, 0, 0}.
const std::array<ClassInfo, kNumClasses>& classes();

struct SynthOptions {
  int sequences = 1;
  int frames = 50;
  uint64_t seed = 0;
  int width = 1242;
  int height = 375;
  bool ego_motion = true;
  bool png = false;  // lossless rgb (.png) instead of .jpg quality 95
};

// Throws mopt::Error naming the bad option.
void validate_options(const SynthOptions& options);
// Parses "WxH" (e.g. "1242x375"); throws mopt::Error on anything else.
cv::Size parse_size(const std::string& text);

struct SynthTrack {
  int track_id = 0;  // 0-based, as in VKITTI2's textgt; instance PNG value = track_id + 1
  int class_id = kCar;
  std::string label;  // Car / Van / Truck
  std::string model;  // shape variant, e.g. Sedan4Door
  std::string color;  // colour name, e.g. Silver
};

// A vehicle whose (amodal) box intersects the image in this frame.
struct SynthObject {
  int track_id = 0;
  int class_id = kCar;
  cv::Rect2f box;      // amodal box of the whole vehicle, image pixels (may extend past the image)
  float depth = 0.0f;  // metres from the camera
  int visible_pixels = 0;  // pixels of this track in the instance map
};

struct SynthFrame {
  cv::Mat rgb;           // CV_8UC3, BGR
  cv::Mat class_map;     // CV_8UC1, project class ids (never void here)
  cv::Mat instance_map;  // CV_32SC1, track_id + 1 on visible thing pixels, 0 elsewhere
  std::vector<SynthObject> objects;
};

// The full occlusion that every sequence of >= 3 frames is built to contain: `track_id` is visible
// in frame first_hidden_frame - 1, has no visible pixel in the next `hidden_frames` (1..3) frames
// while its box stays inside the image behind `occluder_track_id`, and is visible again after.
struct SynthOcclusion {
  int track_id = -1;
  int occluder_track_id = -1;
  int first_hidden_frame = -1;
  int hidden_frames = 0;
};

// One procedural sequence. Construction plans the scene and trajectories (cheap); render() draws a
// frame. Sequence `index` depends only on (seed, index, size, frames, ego_motion), not on how many
// are written.
class SynthSequence {
 public:
  SynthSequence(const SynthOptions& options, int index);
  ~SynthSequence();
  SynthSequence(SynthSequence&&) noexcept;
  SynthSequence& operator=(SynthSequence&&) noexcept;

  int num_frames() const;
  cv::Size size() const;
  const std::vector<SynthTrack>& tracks() const;
  // False only for sequences of fewer than 3 frames, where no such event fits.
  bool has_planned_occlusion() const;
  const SynthOcclusion& planned_occlusion() const;
  SynthFrame render(int frame) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// colors.txt as VKITTI2 writes it: "Category r g b", one line per class, then "Undefined 0 0 0".
std::string colors_txt();
// textgt/info.txt: "trackID label model color", one line per track.
std::string info_txt(const std::vector<SynthTrack>& tracks);
// Class map (project ids) -> BGR colour image per colors.txt; void -> black.
cv::Mat class_map_to_color(const cv::Mat& class_map);
// "Scene01" for index 0.
std::string scene_name(int index);

struct SynthStats {
  int sequences = 0;
  int frames = 0;  // total frames written
  double render_seconds = 0.0;
  double total_seconds = 0.0;  // render + encode + write
  // process CPU time over the same span (wall time suffers on a busy machine)
  double cpu_seconds = 0.0;
};

// Writes the dataset (layout in docs/synth.md):
//   DIR/SceneNN/clone/frames/rgb/Camera_0/rgb_%05d.jpg (or .png)
//   DIR/SceneNN/clone/frames/classSegmentation/Camera_0/classgt_%05d.png   (RGB per colors.txt)
//   DIR/SceneNN/clone/frames/instanceSegmentation/Camera_0/instancegt_%05d.png (trackID+1; 8-bit,
//   or
//        16-bit when the sequence has more than 255 tracks)
//   DIR/SceneNN/clone/colors.txt, DIR/SceneNN/clone/textgt/info.txt
// Each file is written atomically (util::write_file_atomic). Throws mopt::Error on bad options or
// I/O failure.
SynthStats write_synthetic_dataset(const std::string& out_dir, const SynthOptions& options);

}  // namespace mopt::synth
