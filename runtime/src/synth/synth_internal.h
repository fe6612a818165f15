// Internal to the camera generator (synth*.cc): the scene description types and
// SynthSequence::Impl, whose parts live in synth_scene.cc (camera and scene layout),
// synth_traffic.cc (vehicles and the planned occlusion) and synth_render.cc (drawing and shading).
//
// World model: a pinhole camera 1.6 m above a flat ground (X right, Y up, Z forward). A main road
// runs away from the camera to the vanishing point; a 4-lane cross street lies across it at 9..25
// m. Vehicles drive along the cross-street lanes (so they enter and leave at the image sides),
// drawn as side-view silhouettes scaled by f/Z. Stuff is drawn as world-space polygons projected
// every frame, so ego motion (forward travel, yaw and pitch wobble) moves everything consistently.
// Labels are drawn with LINE_8 fills into the class and instance maps at the same time as the rgb,
// far to near, so they are exact and only visible pixels carry an instance id.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <opencv2/core.hpp>
#include <random>
#include <string>
#include <vector>

#include "synth/synth.h"

namespace mopt::synth {

inline constexpr double kCamHeight = 1.6;
// world geometry is clipped to Zc >= 1 m before projection
inline constexpr double kMinDepth = 1.0;
inline constexpr int kShift = 3;  // sub-pixel bits for OpenCV's fill functions (smooth motion)
inline constexpr double kPi = 3.14159265358979323846;

inline uint64_t splitmix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// mt19937_64's output sequence is fixed by the standard; the transforms below are ours, so the same
// seed gives the same scene with any standard library.
class Rng {
 public:
  explicit Rng(uint64_t seed) : gen_(seed) {}
  double uniform() { return static_cast<double>(gen_() >> 11) * 0x1.0p-53; }
  double uniform(double a, double b) { return a + (b - a) * uniform(); }
  int uniform_int(int a, int b) {  // inclusive
    int v = a + static_cast<int>(uniform() * (b - a + 1));
    return std::min(v, b);
  }
  bool chance(double p) { return uniform() < p; }
  double normal() {  // Box-Muller
    double u1 = 1.0 - uniform();
    double u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
  }
  double exponential(double mean) { return -mean * std::log(1.0 - uniform()); }
  uint64_t bits() { return gen_(); }

 private:
  std::mt19937_64 gen_;
};

inline cv::Scalar rgb(double r, double g, double b) { return cv::Scalar(b, g, r); }
inline cv::Scalar scale_color(const cv::Scalar& c, double k) {
  return cv::Scalar(std::min(255.0, c[0] * k), std::min(255.0, c[1] * k),
                    std::min(255.0, c[2] * k));
}
inline cv::Scalar mix(const cv::Scalar& a, const cv::Scalar& b, double t) {
  return cv::Scalar(a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t);
}
inline cv::Scalar jitter(Rng& r, const cv::Scalar& c, double amount) {
  double k = 1.0 + amount * (2.0 * r.uniform() - 1.0);
  return cv::Scalar(std::clamp(c[0] * k + 12 * amount * r.normal(), 0.0, 255.0),
                    std::clamp(c[1] * k + 12 * amount * r.normal(), 0.0, 255.0),
                    std::clamp(c[2] * k + 12 * amount * r.normal(), 0.0, 255.0));
}

// ---------------------------------------------------------------------------------------------------
// Drawing into the three maps at once.

struct Canvas {
  cv::Mat rgb, cls, inst;

  static cv::Point fixed(const cv::Point2d& p) {
    // Clamp far-off-screen points: fill functions work in int with kShift fractional bits.
    constexpr double kLimit = 1 << 26;
    return cv::Point(
        static_cast<int>(std::lround(std::clamp(p.x * (1 << kShift), -kLimit, kLimit))),
        static_cast<int>(std::lround(std::clamp(p.y * (1 << kShift), -kLimit, kLimit))));
  }
  void poly(const std::vector<cv::Point2d>& pts, const cv::Scalar& color, int class_id, int id,
            bool label) {
    if (pts.size() < 3) return;
    std::vector<cv::Point> p(pts.size());
    for (size_t i = 0; i < pts.size(); ++i) p[i] = fixed(pts[i]);
    const cv::Point* data = p.data();
    int n = static_cast<int>(p.size());
    cv::fillPoly(rgb, &data, &n, 1, color, cv::LINE_8, kShift);
    if (label) {
      cv::fillPoly(cls, &data, &n, 1, cv::Scalar(class_id), cv::LINE_8, kShift);
      cv::fillPoly(inst, &data, &n, 1, cv::Scalar(id), cv::LINE_8, kShift);
    }
  }
  void ellipse(const cv::Point2d& c, double rx, double ry, const cv::Scalar& color, int class_id,
               int id, bool label) {
    if (rx < 0.3 || ry < 0.3) return;
    cv::Point pc = fixed(c);
    cv::Size axes(static_cast<int>(std::lround(std::min(rx, 1e6) * (1 << kShift))),
                  static_cast<int>(std::lround(std::min(ry, 1e6) * (1 << kShift))));
    cv::ellipse(rgb, pc, axes, 0, 0, 360, color, cv::FILLED, cv::LINE_8, kShift);
    if (label) {
      cv::ellipse(cls, pc, axes, 0, 0, 360, cv::Scalar(class_id), cv::FILLED, cv::LINE_8, kShift);
      cv::ellipse(inst, pc, axes, 0, 0, 360, cv::Scalar(id), cv::FILLED, cv::LINE_8, kShift);
    }
  }
};

// ---------------------------------------------------------------------------------------------------
// Scene description.

// A stuff primitive in world coordinates: a planar polygon or a fronto-parallel ellipse.
struct Prim {
  bool is_ellipse = false;
  std::vector<cv::Point3d> pts;  // polygon (world)
  cv::Point3d center;            // ellipse (world)
  double rx = 0, ry = 0;         // ellipse radii (m)
  cv::Scalar color;
  uint8_t class_id = kTerrain;
  bool label = true;  // false: rgb-only detail (windows, markings), always inside a labelled prim
};

struct Group {
  double depth = 0;  // sort key (m, world Z at X = 0)
  std::vector<Prim> prims;
};

// A vehicle part in local side-view coordinates: lx from rear (0) to front (L), ly up from the
// ground.
struct Part {
  bool is_circle = false;
  std::vector<cv::Point2d> pts;
  cv::Point2d center;
  double r = 0;
  cv::Scalar color;
  bool label = true;
};

struct Vehicle {
  int class_id = kCar;
  std::string model, color_name;
  double length = 4.2, height = 1.5;
  std::vector<Part> parts;
  // Solid region that hides whatever is behind it (the truck's cargo box), local coordinates.
  double core_x0 = 0, core_x1 = 0, core_y0 = 0, core_y1 = 0;
  int lane = 0;
  double x0 = 0, v = 0;  // X(t) = x0 + v t, in metres and metres/frame; Z from the lane
  int track_id = -1;
  int dir() const { return v >= 0 ? 1 : -1; }
};

struct View {
  double xv = 0, yh = 0, e = 0;  // vanishing point column, horizon row, ego forward travel (m)
};

struct Placement {
  bool in_front = false;  // Zc > kMinDepth
  double cx = 0, yg = 0, scale = 0, zc = 0;
  cv::Rect2d box;
};

inline const char* const kColorNames[] = {"White", "Black", "Silver", "Grey",   "Red",
                                          "Blue",  "Green", "Yellow", "Orange", "Brown"};
inline const double kColorRgb[][3] = {
    {232, 232, 228}, {26, 26, 30}, {176, 179, 184}, {108, 110, 114}, {168, 28, 30},
    {32, 62, 150},   {34, 96, 52}, {222, 182, 40},  {222, 112, 34},  {112, 72, 42}};
inline constexpr int kNumColors = 10;

struct SynthSequence::Impl {
  SynthOptions opt;
  int index = 0;
  int W = 0, H = 0, M = 0;
  double f = 0, cx0 = 0, cy0 = 0;
  uint64_t seq_seed = 0;

  // Ego motion.
  double ego_speed = 0, yaw_amp = 0, yaw_period = 1, yaw_phase = 0, yaw_drift = 0, pitch_amp = 0,
         pitch_period = 1, pitch_phase = 0;
  // Road layout.
  double road_half = 3.8, cross_near = 9, lane_w = 3.5, cross_far = 23, slope = 0;
  static constexpr int kLanes = 4;
  double lane_z[kLanes] = {};
  // Appearance.
  cv::Scalar sky_top, sky_horizon, haze, terrain_color;
  double fog_distance = 300, brightness = 1, gain[3] = {1, 1, 1}, flicker_amp = 0,
         flicker_period = 1;
  double sun = 0.15;  // how much lighter vehicle tops are than their lower bodies
  std::vector<std::pair<cv::Point2d, cv::Point2d>> clouds;  // (centre offset from (cx0, 0), radii)
  std::vector<cv::Scalar> cloud_colors;

  std::vector<Prim> ground;
  std::vector<Group> groups;  // stuff that stands on the ground, sorted far to near
  std::vector<Vehicle> vehicles;
  std::vector<SynthTrack> tracks;
  SynthOcclusion occlusion;
  bool has_occlusion = false;

  // CV_32F, H x (W + 2 pad): smooth per-sequence texture, shifted with the camera yaw
  cv::Mat texture;
  int tex_pad = 0;
  cv::Mat noise;  // CV_16S, (H + 16) x (3 (W + 16)): per-pixel noise, offset randomly per frame
  float class_texture[256] = {};

  // -- camera
  View view(double t) const;
  cv::Point2d project(const View& v, const cv::Point3d& p) const;
  double lane_depth(const Vehicle& veh, double x) const { return lane_z[veh.lane] + slope * x; }

  Placement place(const Vehicle& veh, double t, const View& v) const;
  bool on_image(const cv::Rect2d& b) const;

  // -- construction
  void init(const SynthOptions& options, int idx);

  void build_layout(Rng& r);

  void build_appearance(Rng& r);

  cv::Scalar fogged(const cv::Scalar& c, double depth) const;

  static Prim ground_quad(double x0, double z0, double x1, double z1, double x2, double z2,
                          double x3, double z3, const cv::Scalar& c, uint8_t cls, bool label);
  // A rectangle in a vertical plane from (xa, za) to (xb, zb) on the ground, heights y0..y1.
  static Prim wall(double xa, double za, double xb, double zb, double y0, double y1,
                   const cv::Scalar& c, uint8_t cls, bool label);
  static Prim blob(double x, double y, double z, double rx, double ry, const cv::Scalar& c,
                   uint8_t cls, bool label);
  double cross_z(double base, double x) const { return base + slope * x; }

  void add_pole(Group& g, Rng& r, double x, double z, double height, bool lamp);
  void add_sign(Group& g, Rng& r, double x, double z, double y);
  void add_traffic_light(Group& g, Rng& r, double x, double z);
  void add_guard_rail(Group& g, Rng& r, double xa, double za, double xb, double zb);
  void add_tree(Group& g, Rng& r, double x, double z);
  void add_hedge(Group& g, Rng& r, double xa, double xb, double z);
  void add_building(Group& g, Rng& r, double xa, double xb, double z);

  void build_stuff(Rng& r);

  void build_textures(Rng& r);

  // -- vehicles
  Vehicle make_vehicle(Rng& r, int class_id) const;
  int random_class(Rng& r) const;

  // Plans the guaranteed occlusion: a truck (lane a) passes in front of a farther vehicle (lane b);
  // at the centre time tc the occludee's box is centred on the truck's cargo box, and their
  // relative image speed s is chosen so that exactly K integer frames have the occludee's box
  // inside the box (slack m = s K/2, at 0.5 frame from either threshold). Returns false if this
  // draw gives implausible speeds.
  bool plan_event(Rng& r, int K, int ts, Vehicle& occluder, Vehicle& occludee) const;

  // Vehicles of one lane, spaced along it, covering every position that is visible at some frame.
  void fill_lane(Rng& r, int lane, double speed_signed, const Vehicle* anchor,
                 std::vector<Vehicle>& out) const;

  void plan_traffic(Rng& r);

  // Renders the frames around the planned occlusion and checks it really happens.
  bool verify_event() const;

  // -- rendering
  void draw_prim(Canvas& c, const View& v, const Prim& p) const;

  void draw_vehicle(Canvas& c, const Vehicle& veh, const Placement& p, bool labels_only) const;

  SynthFrame render(int t, bool labels_only) const;

  // Texture, lighting and sensor noise on the rgb; then a light blur (the labels stay hard).
  void shade(Canvas& c, int t, const View& v) const;
};

}  // namespace mopt::synth
