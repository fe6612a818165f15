// Procedural Virtual-KITTI-2-style sequences. See synth.h and docs/synth.md.
//
// World model: a pinhole camera 1.6 m above a flat ground (X right, Y up, Z forward). A main road
// runs away from the camera to the vanishing point; a 4-lane cross street lies across it at 9..25
// m. Vehicles drive along the cross-street lanes (so they enter and leave at the image sides),
// drawn as side-view silhouettes scaled by f/Z. Stuff is drawn as world-space polygons projected
// every frame, so ego motion (forward travel, yaw and pitch wobble) moves everything consistently.
// Labels are drawn with LINE_8 fills into the class and instance maps at the same time as the rgb,
// far to near, so they are exact and only visible pixels carry an instance id.
#include "io/synth.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>

#include "mopt/error.h"
#include "util/atomic_file.h"

namespace mopt::synth {

namespace fs = std::filesystem;

const std::array<ClassInfo, kNumClasses>& classes() {
  static const std::array<ClassInfo, kNumClasses> table = {{
      {"Terrain", 210, 0, 200},
      {"Sky", 90, 200, 255},
      {"Tree", 0, 199, 0},
      {"Vegetation", 90, 240, 0},
      {"Building", 140, 140, 140},
      {"Road", 100, 60, 100},
      {"GuardRail", 250, 100, 255},
      {"TrafficSign", 255, 255, 0},
      {"TrafficLight", 200, 200, 0},
      {"Pole", 255, 130, 0},
      {"Misc", 80, 80, 80},
      {"Truck", 160, 60, 60},
      {"Car", 255, 127, 80},
      {"Van", 0, 139, 139},
  }};
  return table;
}

namespace {

constexpr double kCamHeight = 1.6;
constexpr double kMinDepth = 1.0;  // world geometry is clipped to Zc >= 1 m before projection
constexpr int kShift = 3;          // sub-pixel bits for OpenCV's fill functions (smooth motion)
constexpr double kPi = 3.14159265358979323846;

uint64_t splitmix64(uint64_t x) {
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

cv::Scalar rgb(double r, double g, double b) { return cv::Scalar(b, g, r); }
cv::Scalar scale_color(const cv::Scalar& c, double k) {
  return cv::Scalar(std::min(255.0, c[0] * k), std::min(255.0, c[1] * k),
                    std::min(255.0, c[2] * k));
}
cv::Scalar mix(const cv::Scalar& a, const cv::Scalar& b, double t) {
  return cv::Scalar(a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t);
}
cv::Scalar jitter(Rng& r, const cv::Scalar& c, double amount) {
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

const char* const kColorNames[] = {"White", "Black", "Silver", "Grey",   "Red",
                                   "Blue",  "Green", "Yellow", "Orange", "Brown"};
const double kColorRgb[][3] = {{232, 232, 228}, {26, 26, 30},  {176, 179, 184}, {108, 110, 114},
                               {168, 28, 30},   {32, 62, 150}, {34, 96, 52},    {222, 182, 40},
                               {222, 112, 34},  {112, 72, 42}};
constexpr int kNumColors = 10;

}  // namespace

// ---------------------------------------------------------------------------------------------------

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

  cv::Mat
      texture;  // CV_32F, H x (W + 2 pad): smooth per-sequence texture, shifted with the camera yaw
  int tex_pad = 0;
  cv::Mat noise;  // CV_16S, (H + 16) x (3 (W + 16)): per-pixel noise, offset randomly per frame
  float class_texture[256] = {};

  // -- camera
  // ----------------------------------------------------------------------------------------
  View view(double t) const {
    View v;
    v.e = ego_speed * t;
    v.xv = cx0 + yaw_amp * std::sin(2 * kPi * t / yaw_period + yaw_phase) + yaw_drift * t;
    v.yh = cy0 + pitch_amp * std::sin(2 * kPi * t / pitch_period + pitch_phase);
    return v;
  }
  cv::Point2d project(const View& v, const cv::Point3d& p) const {
    double zc = p.z - v.e;
    return {v.xv + f * p.x / zc, v.yh + f * (kCamHeight - p.y) / zc};
  }
  double lane_depth(const Vehicle& veh, double x) const { return lane_z[veh.lane] + slope * x; }

  Placement place(const Vehicle& veh, double t, const View& v) const {
    Placement p;
    double x = veh.x0 + veh.v * t;
    p.zc = lane_depth(veh, x) - v.e;
    if (p.zc <= kMinDepth) return p;
    p.in_front = true;
    p.scale = f / p.zc;
    p.cx = v.xv + f * x / p.zc;
    p.yg = v.yh + f * kCamHeight / p.zc;
    double half = 0.5 * veh.length * p.scale;
    p.box = cv::Rect2d(p.cx - half, p.yg - veh.height * p.scale, 2 * half, veh.height * p.scale);
    return p;
  }
  bool on_image(const cv::Rect2d& b) const {
    return b.x + b.width > 0 && b.x < W && b.y + b.height > 0 && b.y < H;
  }

  // -- construction
  // --------------------------------------------------------------------------------
  void init(const SynthOptions& options, int idx) {
    validate_options(options);
    opt = options;
    index = idx;
    W = opt.width;
    H = opt.height;
    M = opt.frames;
    seq_seed = splitmix64(opt.seed ^ splitmix64(0x5EC0000ull + static_cast<uint64_t>(idx)));
    Rng r(seq_seed);
    f = std::min(0.58 * W, 1.92 * H);  // KITTI's focal length (721 px at 1242 wide)
    cx0 = 0.5 * W + r.uniform(-0.02, 0.02) * W;
    cy0 = r.uniform(0.40, 0.44) * H;
    build_layout(r);
    build_appearance(r);
    build_stuff(r);
    build_textures(r);
    plan_traffic(r);
  }

  void build_layout(Rng& r) {
    road_half = r.uniform(3.3, 4.3);
    cross_near = r.uniform(8.5, 10.0);
    lane_w = r.uniform(3.2, 3.7);
    cross_far = cross_near + kLanes * lane_w;
    slope = r.uniform(-0.06, 0.06);
    for (int k = 0; k < kLanes; ++k) lane_z[k] = cross_near + lane_w * (k + 0.5);
    if (opt.ego_motion && M > 1) {
      // Forward travel of at most 2.5 m over the sequence keeps the nearest lane > 7 m away.
      ego_speed = std::min(0.2, r.uniform(0.0, 2.5) / (M - 1));
      yaw_amp = r.uniform(0.005, 0.025) * W;
      yaw_period = r.uniform(40, 120);
      yaw_phase = r.uniform(0, 2 * kPi);
      yaw_drift = r.uniform(-0.02, 0.02) * W / std::max(1, M - 1);
      pitch_amp = r.uniform(0.0, 0.006) * H;
      pitch_period = r.uniform(8, 20);
      pitch_phase = r.uniform(0, 2 * kPi);
    } else {
      (void)r.uniform();  // keep the stream aligned whether or not ego motion is on
    }
  }

  void build_appearance(Rng& r) {
    bool overcast = r.chance(0.3);
    if (overcast) {
      sky_top = jitter(r, rgb(150, 158, 170), 0.06);
      sky_horizon = jitter(r, rgb(200, 204, 210), 0.04);
    } else {
      sky_top = jitter(r, rgb(60, 120, 200), 0.1);
      sky_horizon = jitter(r, rgb(175, 205, 235), 0.05);
    }
    haze = sky_horizon;
    terrain_color = jitter(r, r.chance(0.5) ? rgb(120, 110, 80) : rgb(105, 118, 70), 0.1);
    fog_distance = r.uniform(150, 600);
    brightness = overcast ? r.uniform(0.78, 0.95) : r.uniform(0.9, 1.12);
    double warm = r.uniform(-0.06, 0.06);
    gain[0] = 1.0 - warm;  // B
    gain[1] = 1.0;
    gain[2] = 1.0 + warm;  // R
    flicker_amp = r.uniform(0.0, 0.03);
    flicker_period = r.uniform(15, 50);
    sun = overcast ? r.uniform(0.04, 0.1) : r.uniform(0.12, 0.25);
    int n_clouds = r.uniform_int(0, 6);
    for (int i = 0; i < n_clouds; ++i) {
      double ry = r.uniform(0.02, 0.06) * H;
      double cy = r.uniform(0.05, 0.3) * cy0;
      cy = std::min(cy, cy0 - ry - 0.03 * H);  // clouds stay above the horizon
      if (cy - ry < -0.5 * H) continue;
      clouds.push_back({{r.uniform(-0.7, 0.7) * W, cy}, {r.uniform(0.05, 0.18) * W, ry}});
      cloud_colors.push_back(mix(sky_top, rgb(245, 245, 248), r.uniform(0.4, 0.8)));
    }
  }

  cv::Scalar fogged(const cv::Scalar& c, double depth) const {
    return mix(c, haze, 1.0 - std::exp(-std::max(0.0, depth) / fog_distance));
  }

  static Prim ground_quad(double x0, double z0, double x1, double z1, double x2, double z2,
                          double x3, double z3, const cv::Scalar& c, uint8_t cls, bool label) {
    Prim p;
    p.pts = {{x0, 0, z0}, {x1, 0, z1}, {x2, 0, z2}, {x3, 0, z3}};
    p.color = c;
    p.class_id = cls;
    p.label = label;
    return p;
  }
  // A rectangle in a vertical plane from (xa, za) to (xb, zb) on the ground, heights y0..y1.
  static Prim wall(double xa, double za, double xb, double zb, double y0, double y1,
                   const cv::Scalar& c, uint8_t cls, bool label) {
    Prim p;
    p.pts = {{xa, y0, za}, {xb, y0, zb}, {xb, y1, zb}, {xa, y1, za}};
    p.color = c;
    p.class_id = cls;
    p.label = label;
    return p;
  }
  static Prim blob(double x, double y, double z, double rx, double ry, const cv::Scalar& c,
                   uint8_t cls, bool label) {
    Prim p;
    p.is_ellipse = true;
    p.center = {x, y, z};
    p.rx = rx;
    p.ry = ry;
    p.color = c;
    p.class_id = cls;
    p.label = label;
    return p;
  }
  double cross_z(double base, double x) const { return base + slope * x; }

  void add_pole(Group& g, Rng& r, double x, double z, double height, bool lamp) {
    cv::Scalar pc = fogged(jitter(r, rgb(95, 98, 102), 0.15), z);
    double w = 0.09;
    g.prims.push_back(wall(x - w, z, x + w, z, 0, height, pc, kPole, true));
    if (lamp) {  // street-lamp arm and head, part of the pole
      double s = x < 0 ? 1 : -1;
      g.prims.push_back(wall(x, z, x + s * 1.4, z, height - 0.12, height, pc, kPole, true));
      g.prims.push_back(
          wall(x + s * 1.1, z, x + s * 1.6, z, height - 0.25, height - 0.05, pc, kPole, true));
    }
  }
  void add_sign(Group& g, Rng& r, double x, double z, double y) {
    int shape = r.uniform_int(0, 2);
    cv::Scalar face = fogged(jitter(r,
                                    shape == 0   ? rgb(200, 30, 30)
                                    : shape == 1 ? rgb(240, 240, 235)
                                                 : rgb(30, 70, 170),
                                    0.1),
                             z);
    cv::Scalar inner = fogged(shape == 1 ? rgb(200, 30, 30) : rgb(240, 240, 240), z);
    double s = r.uniform(0.3, 0.42);
    if (shape == 0) {
      g.prims.push_back(blob(x, y, z, s, s, face, kTrafficSign, true));
      g.prims.push_back(blob(x, y, z, 0.7 * s, 0.7 * s, inner, kTrafficSign, false));
    } else if (shape == 1) {
      Prim p;
      p.pts = {{x - s, y + 0.6 * s, z}, {x + s, y + 0.6 * s, z}, {x, y - 1.1 * s, z}};
      p.color = inner;
      p.class_id = kTrafficSign;
      g.prims.push_back(p);
      Prim q = p;
      q.pts = {{x - 0.6 * s, y + 0.35 * s, z}, {x + 0.6 * s, y + 0.35 * s, z}, {x, y - 0.7 * s, z}};
      q.color = face;
      q.label = false;
      g.prims.push_back(q);
    } else {
      g.prims.push_back(
          wall(x - s, z, x + s, z, y - 0.7 * s, y + 0.7 * s, face, kTrafficSign, true));
      g.prims.push_back(wall(x - 0.6 * s, z, x + 0.6 * s, z, y - 0.15 * s, y + 0.15 * s, inner,
                             kTrafficSign, false));
    }
  }
  void add_traffic_light(Group& g, Rng& r, double x, double z) {
    double height = r.uniform(3.2, 4.2);
    add_pole(g, r, x, z, height, false);
    cv::Scalar box = fogged(rgb(35, 35, 38), z);
    double y0 = height, y1 = height + 1.0;
    g.prims.push_back(wall(x - 0.2, z, x + 0.2, z, y0, y1, box, kTrafficLight, true));
    int lit = r.uniform_int(0, 2);
    const cv::Scalar on[3] = {rgb(255, 40, 30), rgb(255, 200, 40), rgb(60, 255, 120)};
    for (int i = 0; i < 3; ++i) {
      cv::Scalar c = i == lit ? on[i] : scale_color(on[i], 0.25);
      g.prims.push_back(blob(x, y1 - 0.18 - 0.32 * i, z, 0.11, 0.11, c, kTrafficLight, false));
    }
  }
  void add_guard_rail(Group& g, Rng& r, double xa, double za, double xb, double zb) {
    cv::Scalar c = fogged(jitter(r, rgb(168, 172, 176), 0.08), std::min(za, zb));
    g.prims.push_back(wall(xa, za, xb, zb, 0.45, 0.78, c, kGuardRail, true));
    g.prims.push_back(wall(xa, za, xb, zb, 0.58, 0.64, scale_color(c, 0.8), kGuardRail, false));
    double len = std::hypot(xb - xa, zb - za);
    int posts = static_cast<int>(len / 2.0);
    for (int i = 0; i <= posts && posts > 0; ++i) {
      double t = static_cast<double>(i) / posts;
      double x = xa + (xb - xa) * t, z = za + (zb - za) * t;
      g.prims.push_back(
          wall(x - 0.06, z, x + 0.06, z, 0, 0.72, scale_color(c, 0.7), kGuardRail, true));
    }
  }
  void add_tree(Group& g, Rng& r, double x, double z) {
    double trunk = r.uniform(1.4, 3.0);
    double rx = r.uniform(1.3, 2.8), ry = r.uniform(1.6, 3.4);
    cv::Scalar tc = fogged(jitter(r, rgb(85, 62, 40), 0.15), z);
    cv::Scalar cc = fogged(jitter(r, rgb(40, 100, 38), 0.2), z);
    g.prims.push_back(wall(x - 0.16, z, x + 0.16, z, 0, trunk + 0.5 * ry, tc, kTree, true));
    g.prims.push_back(blob(x, trunk + ry, z, rx, ry, cc, kTree, true));
    g.prims.push_back(blob(x - 0.3 * rx, trunk + 1.2 * ry, z, 0.45 * rx, 0.4 * ry,
                           scale_color(cc, 1.2), kTree, false));
    g.prims.push_back(blob(x + 0.35 * rx, trunk + 0.7 * ry, z, 0.4 * rx, 0.35 * ry,
                           scale_color(cc, 0.8), kTree, false));
  }
  void add_hedge(Group& g, Rng& r, double xa, double xb, double z) {
    double h = r.uniform(0.8, 1.5);
    cv::Scalar c = fogged(jitter(r, rgb(70, 135, 45), 0.15), z);
    g.prims.push_back(wall(xa, z, xb, z, 0, h, c, kVegetation, true));
    for (double x = xa + 0.5; x < xb - 0.3; x += r.uniform(0.8, 1.6))
      g.prims.push_back(
          blob(x, h, z, r.uniform(0.4, 0.8), r.uniform(0.2, 0.4), c, kVegetation, true));
  }
  void add_building(Group& g, Rng& r, double xa, double xb, double z) {
    static const double kFacades[][3] = {{200, 190, 170}, {150, 150, 155}, {160, 90, 70},
                                         {225, 222, 215}, {170, 185, 200}, {120, 105, 95}};
    double h = r.uniform(6, 22);
    int k = r.uniform_int(0, 5);
    cv::Scalar c = fogged(jitter(r, rgb(kFacades[k][0], kFacades[k][1], kFacades[k][2]), 0.1), z);
    g.prims.push_back(wall(xa, z, xb, z, 0, h, c, kBuilding, true));
    g.prims.push_back(wall(xa, z, xb, z, h - 0.5, h, scale_color(c, 0.75), kBuilding, false));
    cv::Scalar glass = fogged(jitter(r, rgb(60, 75, 95), 0.2), z);
    double ww = r.uniform(0.9, 1.6), wh = r.uniform(1.1, 1.7), pitch = ww + r.uniform(0.8, 2.0);
    for (double y = 1.2; y + wh < h - 0.8; y += 3.0) {
      for (double x = xa + 0.8; x + ww < xb - 0.6; x += pitch)
        g.prims.push_back(wall(x, z, x + ww, z, y, y + wh, glass, kBuilding, false));
    }
  }

  void build_stuff(Rng& r) {
    cv::Scalar road = jitter(r, rgb(78, 78, 82), 0.12);
    cv::Scalar road_far = fogged(road, 200);
    cv::Scalar marking = rgb(215, 215, 205);
    const double far = 3000;
    // Ground, drawn first (everything else stands on it).
    ground.push_back(ground_quad(-road_half, kMinDepth, road_half, kMinDepth, road_half, far,
                                 -road_half, far, road_far, kRoad, true));
    ground.push_back(ground_quad(-road_half, kMinDepth, road_half, kMinDepth, road_half, 60,
                                 -road_half, 60, road, kRoad, true));
    for (int s = -1; s <= 1; s += 2) {  // near verges: grass or dirt
      bool grass = r.chance(0.5);
      cv::Scalar c = grass ? jitter(r, rgb(80, 130, 50), 0.12) : terrain_color;
      double xi = s * (road_half + r.uniform(0.0, 0.8)), xo = s * 120.0;
      ground.push_back(ground_quad(xi, kMinDepth, xo, kMinDepth, xo, cross_z(cross_near, xo), xi,
                                   cross_z(cross_near, xi), c, grass ? kVegetation : kTerrain,
                                   true));
      if (r.chance(0.5)) {  // far-side lawn between the cross street and the buildings
        double xa = s * (road_half + 1.5);
        cv::Scalar lc = fogged(jitter(r, rgb(85, 135, 55), 0.12), cross_far + 3);
        double z0 = cross_far + 1.0, z1 = cross_far + r.uniform(2.5, 4.5);
        ground.push_back(ground_quad(xa, cross_z(z0, xa), xo, cross_z(z0, xo), xo, cross_z(z1, xo),
                                     xa, cross_z(z1, xa), lc, kVegetation, true));
      }
    }
    ground.push_back(ground_quad(-120, cross_z(cross_near, -120), 120, cross_z(cross_near, 120),
                                 120, cross_z(cross_far, 120), -120, cross_z(cross_far, -120), road,
                                 kRoad, true));
    // Markings (rgb only): main-road centre dashes and cross-street lane dashes.
    for (double z = 2.0; z < cross_near - 2.0; z += 8.0)
      ground.push_back(
          ground_quad(-0.08, z, 0.08, z, 0.08, z + 3, -0.08, z + 3, marking, kRoad, false));
    for (double z = cross_far + 2.0; z < 150; z += 9.0)
      ground.push_back(ground_quad(-0.08, z, 0.08, z, 0.08, z + 3, -0.08, z + 3, fogged(marking, z),
                                   kRoad, false));
    double dash_phase = r.uniform(0, 8);
    for (int k = 1; k < kLanes; ++k) {
      double zb = cross_near + k * lane_w;
      double hw = k == kLanes / 2 ? 0.1 : 0.07;
      for (double x = -60 + dash_phase; x < 60; x += k == kLanes / 2 ? 5.0 : 8.0) {
        double x1 = x + 3.0;
        ground.push_back(ground_quad(x, cross_z(zb - hw, x), x1, cross_z(zb - hw, x1), x1,
                                     cross_z(zb + hw, x1), x, cross_z(zb + hw, x), marking, kRoad,
                                     false));
      }
    }

    // Far side of the cross street: rail or hedge, poles with lamps and signs, trees, buildings.
    for (int s = -1; s <= 1; s += 2) {
      double inner = s * (road_half + 1.2), outer = s * 90.0;
      double z_edge = cross_far + 0.6;
      if (r.chance(0.5)) {
        Group g;
        g.depth = z_edge;
        add_guard_rail(g, r, inner, cross_z(z_edge, inner), outer, cross_z(z_edge, outer));
        groups.push_back(std::move(g));
      } else if (r.chance(0.5)) {
        Group g;
        g.depth = z_edge + 1.6;
        double zh = z_edge + 1.6;
        add_hedge(g, r, std::min(inner, outer), std::max(inner, outer), zh);
        groups.push_back(std::move(g));
      }
      for (double x = s * (road_half + r.uniform(1.5, 4.0)); std::abs(x) < 70;
           x += s * r.uniform(12, 28)) {
        Group g;
        double z = cross_z(cross_far + 1.2, x);
        g.depth = z;
        add_pole(g, r, x, z, r.uniform(5.5, 8.0), r.chance(0.6));
        if (r.chance(0.4)) add_sign(g, r, x, z - 0.05, r.uniform(2.2, 2.8));
        groups.push_back(std::move(g));
      }
      for (double x = s * (road_half + r.uniform(2, 6)); std::abs(x) < 80;
           x += s * r.uniform(6, 16)) {
        if (!r.chance(0.6)) continue;
        Group g;
        double z = cross_z(cross_far + r.uniform(2.5, 4.0), x);
        g.depth = z;
        add_tree(g, r, x, z);
        groups.push_back(std::move(g));
      }
      if (r.chance(0.5)) {  // a kiosk / utility box
        Group g;
        double x = s * r.uniform(road_half + 3, 20), z = cross_z(cross_far + 2.0, x);
        g.depth = z;
        double w = r.uniform(0.8, 2.5), h = r.uniform(1.0, 2.2);
        cv::Scalar c = fogged(jitter(r, rgb(90, 100, 90), 0.25), z);
        g.prims.push_back(wall(x - w / 2, z, x + w / 2, z, 0, h, c, kMisc, true));
        g.prims.push_back(
            wall(x - w / 2, z, x + w / 2, z, h - 0.15, h, scale_color(c, 0.7), kMisc, false));
        groups.push_back(std::move(g));
      }
      double x = s * (road_half + r.uniform(3, 6));
      while (std::abs(x) < 100) {
        double w = r.uniform(8, 25);
        double z = cross_far + r.uniform(4, 16);
        double xa = s > 0 ? x : x - w, xb = s > 0 ? x + w : x;
        Group g;
        g.depth = z;
        add_building(g, r, xa, xb, z);
        groups.push_back(std::move(g));
        x += s * (w + r.uniform(0, 6));
      }
    }
    // Distant buildings and trees seen along the main road.
    for (double x = -40 + r.uniform(0, 10); x < 40; x += r.uniform(8, 20)) {
      Group g;
      double z = r.uniform(110, 200);
      g.depth = z;
      if (r.chance(0.6)) {
        add_building(g, r, x, x + r.uniform(8, 18), z);
      } else {
        add_tree(g, r, x, z);
      }
      groups.push_back(std::move(g));
    }
    // Near corners of the crossing: traffic lights, signs, guard rails along the main road.
    for (int s = -1; s <= 1; s += 2) {
      if (r.chance(0.7)) {
        Group g;
        double x = s * (road_half + r.uniform(0.8, 1.5)), z = cross_z(cross_near, x) - 1.0;
        g.depth = z;
        add_traffic_light(g, r, x, z);
        groups.push_back(std::move(g));
      }
      if (r.chance(0.6)) {
        Group g;
        double x = s * (road_half + r.uniform(1.5, 2.5)),
               z = cross_z(cross_near, x) - r.uniform(2, 3.5);
        g.depth = z;
        add_pole(g, r, x, z, r.uniform(2.4, 2.9), false);
        add_sign(g, r, x, z - 0.05, r.uniform(2.0, 2.5));
        groups.push_back(std::move(g));
      }
      if (r.chance(0.5)) {
        Group g;
        double x = s * (road_half + 0.6), z1 = cross_z(cross_near, x) - 3.5;
        g.depth = z1;
        add_guard_rail(g, r, x, kMinDepth, x, z1);
        groups.push_back(std::move(g));
      }
      if (r.chance(0.5)) {
        Group g;
        double z = r.uniform(4.5, 7.0), x = s * (road_half + r.uniform(2.5, 4.5));
        g.depth = z;
        cv::Scalar c = jitter(r, rgb(60, 120, 40), 0.15);
        g.prims.push_back(
            blob(x, 0.5, z, r.uniform(0.8, 1.6), r.uniform(0.5, 0.9), c, kVegetation, true));
        groups.push_back(std::move(g));
      }
    }
    std::stable_sort(groups.begin(), groups.end(),
                     [](const Group& a, const Group& b) { return a.depth > b.depth; });
  }

  void build_textures(Rng& r) {
    tex_pad = static_cast<int>(std::ceil(yaw_amp + std::abs(yaw_drift) * M)) + 2;
    int tw = W + 2 * tex_pad;
    auto layer = [&](int cells_x, double amp) {
      int cw = std::max(2, cells_x), ch = std::max(2, cells_x * H / tw + 2);
      cv::Mat small(ch, cw, CV_32F);
      for (int y = 0; y < ch; ++y)
        for (int x = 0; x < cw; ++x)
          small.at<float>(y, x) = static_cast<float>(amp * (2 * r.uniform() - 1));
      cv::Mat big;
      cv::resize(small, big, cv::Size(tw, H), 0, 0, cv::INTER_CUBIC);
      return big;
    };
    texture = layer(24, 0.6) + layer(std::max(8, tw / 12), 0.5) + layer(std::max(8, tw / 3), 0.35);
    noise.create(H + 16, 3 * (W + 16), CV_16S);
    double sigma = r.uniform(2.0, 4.5);
    for (int y = 0; y < noise.rows; ++y) {
      int16_t* row = noise.ptr<int16_t>(y);
      for (int x = 0; x < noise.cols; x += 4) {
        uint64_t b = r.bits();
        for (int k = 0; k < 4 && x + k < noise.cols; ++k) {
          // Sum of two bytes minus their mean: a triangular, roughly normal variate (sd ~104).
          int v = static_cast<int>((b >> (16 * k)) & 0xFF) +
                  static_cast<int>((b >> (16 * k + 8)) & 0xFF) - 255;
          row[x + k] = static_cast<int16_t>(std::lround(v * sigma / 104.0));
        }
      }
    }
    const float amp[kNumClasses] = {0.22f, 0.03f, 0.28f, 0.26f, 0.10f, 0.09f, 0.05f,
                                    0.03f, 0.03f, 0.05f, 0.08f, 0.05f, 0.05f, 0.05f};
    for (int c = 0; c < kNumClasses; ++c)
      class_texture[c] = amp[c] * static_cast<float>(r.uniform(0.7, 1.3));
  }

  // -- vehicles
  // ------------------------------------------------------------------------------------
  Vehicle make_vehicle(Rng& r, int class_id) const {
    Vehicle v;
    v.class_id = class_id;
    int ci = r.uniform_int(0, kNumColors - 1);
    v.color_name = kColorNames[ci];
    cv::Scalar body = jitter(r, rgb(kColorRgb[ci][0], kColorRgb[ci][1], kColorRgb[ci][2]), 0.08);
    cv::Scalar dark = scale_color(body, 1.0 - sun - 0.1);
    cv::Scalar light = scale_color(body, 1.0 + sun);
    cv::Scalar glass = jitter(r, rgb(45, 55, 68), 0.15);
    cv::Scalar tyre = rgb(22, 22, 24), hub = jitter(r, rgb(150, 150, 155), 0.1);
    cv::Scalar tail = rgb(190, 20, 20), head = rgb(240, 235, 200);
    auto poly = [](std::vector<cv::Point2d> pts, cv::Scalar c, bool label) {
      Part p;
      p.pts = std::move(pts);
      p.color = c;
      p.label = label;
      return p;
    };
    auto rect = [&](double x0, double y0, double x1, double y1, cv::Scalar c, bool label) {
      return poly({{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}}, c, label);
    };
    auto circle = [](double x, double y, double rad, cv::Scalar c, bool label) {
      Part p;
      p.is_circle = true;
      p.center = {x, y};
      p.r = rad;
      p.color = c;
      p.label = label;
      return p;
    };
    if (class_id == kCar) {
      int variant = r.uniform_int(0, 2);
      const char* models[] = {"Sedan4Door", "Hatchback", "Coupe"};
      v.model = models[variant];
      double L = r.uniform(3.9, 4.7), H = r.uniform(1.35, 1.55), wr = r.uniform(0.3, 0.34);
      double cl = 0.22, belt = r.uniform(0.82, 0.95);
      double back = variant == 1 ? 0.05 : 0.16, roof0 = variant == 1 ? 0.1 : 0.3;
      double roof1 = variant == 2 ? 0.58 : 0.64, wind = variant == 2 ? 0.84 : 0.8;
      v.length = L;
      v.height = H;
      v.parts.push_back(poly({{0.02 * L, cl},
                              {0, cl + 0.15},
                              {0, belt},
                              {0.8 * L, belt},
                              {L, belt - 0.14},
                              {L, cl + 0.12},
                              {0.98 * L, cl}},
                             body, true));
      v.parts.push_back(
          poly({{back * L, belt}, {roof0 * L, H}, {roof1 * L, H}, {wind * L, belt}}, body, true));
      v.parts.push_back(rect(0.04 * L, belt - 0.14, 0.96 * L, belt - 0.05, light, false));
      v.parts.push_back(rect(0.06 * L, cl + 0.02, 0.94 * L, cl + 0.14, dark, false));
      double i0 = back * L + 0.12, i1 = wind * L - 0.14;
      v.parts.push_back(poly({{i0, belt + 0.04},
                              {roof0 * L + 0.1, H - 0.06},
                              {roof1 * L - 0.06, H - 0.06},
                              {i1, belt + 0.04}},
                             glass, false));
      v.parts.push_back(rect(0.47 * L, belt + 0.02, 0.47 * L + 0.08, H - 0.04, body, false));
      v.parts.push_back(rect(0.0, belt - 0.2, 0.03 * L, belt - 0.06, tail, false));
      v.parts.push_back(rect(0.97 * L, belt - 0.28, L, belt - 0.18, head, false));
      for (double x : {0.19 * L, 0.8 * L}) {
        v.parts.push_back(circle(x, wr, wr, tyre, true));
        v.parts.push_back(circle(x, wr, 0.55 * wr, hub, false));
      }
    } else if (class_id == kVan) {
      bool mini = r.chance(0.4);
      v.model = mini ? "Minivan" : "Van";
      double L = mini ? r.uniform(4.6, 5.0) : r.uniform(4.9, 5.6);
      double H = mini ? r.uniform(1.85, 2.05) : r.uniform(2.1, 2.5), wr = r.uniform(0.34, 0.38);
      double cl = 0.28;
      v.length = L;
      v.height = H;
      v.parts.push_back(poly({{0, cl},
                              {0, H - 0.06},
                              {0.03 * L, H},
                              {0.8 * L, H},
                              {0.93 * L, 0.6 * H},
                              {L, 0.53 * H},
                              {L, cl + 0.1},
                              {0.98 * L, cl}},
                             body, true));
      v.parts.push_back(rect(0.02 * L, 0.62 * H, 0.78 * L, 0.9 * H, mini ? glass : light, false));
      v.parts.push_back(
          poly({{0.8 * L, 0.95 * H}, {0.915 * L, 0.63 * H}, {0.79 * L, 0.63 * H}}, glass, false));
      v.parts.push_back(rect(0.02 * L, cl + 0.02, 0.97 * L, cl + 0.16, dark, false));
      v.parts.push_back(rect(0.5 * L, cl + 0.2, 0.5 * L + 0.05, 0.6 * H, dark, false));
      v.parts.push_back(rect(0.0, 0.45 * H, 0.025 * L, 0.6 * H, tail, false));
      v.parts.push_back(rect(0.975 * L, 0.38 * H, L, 0.48 * H, head, false));
      for (double x : {0.18 * L, 0.83 * L}) {
        v.parts.push_back(circle(x, wr, wr, tyre, true));
        v.parts.push_back(circle(x, wr, 0.55 * wr, hub, false));
      }
    } else {
      bool lorry = r.chance(0.5);
      v.model = lorry ? "Lorry" : "BoxTruck";
      double lb = lorry ? r.uniform(6.5, 8.5) : r.uniform(5.0, 6.5), hb = r.uniform(3.2, 3.8);
      double lc = r.uniform(2.0, 2.4), hc = r.uniform(2.7, 3.1), gap = 0.3,
             wr = r.uniform(0.46, 0.52);
      double L = lb + gap + lc, box_bottom = 0.5;
      v.length = L;
      v.height = hb;
      cv::Scalar cargo =
          r.chance(0.6) ? jitter(r, rgb(225, 225, 220), 0.08) : jitter(r, body, 0.15);
      v.parts.push_back(rect(0.1, 0.35, L - 0.2, 0.75, rgb(40, 40, 42), true));  // chassis rail
      v.parts.push_back(rect(0, box_bottom, lb, hb, cargo, true));
      v.parts.push_back(
          rect(0.02, hb - 0.15, lb - 0.02, hb - 0.05, scale_color(cargo, 0.8), false));
      v.parts.push_back(
          rect(0.15 * lb, 0.45 * hb, 0.85 * lb, 0.55 * hb, jitter(r, body, 0.1), false));
      double c0 = lb + gap;
      v.parts.push_back(
          poly({{c0, 0.4}, {c0, hc}, {L - 0.3, hc}, {L, hc - 0.55}, {L, 0.4}}, body, true));
      v.parts.push_back(poly({{c0 + 0.45 * lc, hc - 0.15},
                              {L - 0.35, hc - 0.15},
                              {L - 0.08, hc - 0.6},
                              {L - 0.08, 0.62 * hc},
                              {c0 + 0.45 * lc, 0.62 * hc}},
                             glass, false));
      v.parts.push_back(rect(c0 + 0.05, 0.42, L - 0.05, 0.6, dark, false));
      v.parts.push_back(rect(L - 0.06, 0.62, L, 0.8, head, false));
      v.parts.push_back(rect(0.0, 0.6, 0.04, 0.85, tail, false));
      std::vector<double> wheels = {0.15 * lb + wr, 0.15 * lb + 3.2 * wr, c0 + 0.5 * lc};
      if (!lorry) wheels.erase(wheels.begin() + 1);
      for (double x : wheels) {
        v.parts.push_back(circle(x, wr, wr, tyre, true));
        v.parts.push_back(circle(x, wr, 0.5 * wr, hub, false));
      }
      v.core_x0 = 0.05;
      v.core_x1 = lb - 0.05;
      v.core_y0 = box_bottom + 0.02;
      v.core_y1 = hb - 0.02;
    }
    return v;
  }
  int random_class(Rng& r) const {
    double u = r.uniform();
    return u < 0.58 ? kCar : u < 0.83 ? kVan : kTruck;
  }

  // Plans the guaranteed occlusion: a truck (lane a) passes in front of a farther vehicle (lane b);
  // at the centre time tc the occludee's box is centred on the truck's cargo box, and their
  // relative image speed s is chosen so that exactly K integer frames have the occludee's box
  // inside the box (slack m = s K/2, at 0.5 frame from either threshold). Returns false if this
  // draw gives implausible speeds.
  bool plan_event(Rng& r, int K, int ts, Vehicle& occluder, Vehicle& occludee) const {
    double tc = ts + 0.5 * (K - 1);
    int la = r.uniform_int(0, 1);
    int lb = r.uniform_int(la + 2, kLanes - 1);
    occluder = make_vehicle(r, kTruck);
    occludee = make_vehicle(r, r.chance(0.8) ? (r.chance(0.6) ? kCar : kVan) : kTruck);
    occluder.lane = la;
    occludee.lane = lb;
    int dir1 = r.chance(0.5) ? 1 : -1;
    occluder.v = dir1 * r.uniform(0.5, 1.4);
    double margin = 1.5 + 0.002 * W;
    double x_target = r.uniform(0.38, 0.62) * W;
    View vc = view(tc), vn = view(tc + 1);
    double q = (x_target - vc.xv) / f;
    // Offset of the cargo box's centre from the vehicle's centre along X (the truck faces its
    // motion).
    double d1 = dir1 * (0.5 * (occluder.core_x0 + occluder.core_x1) - 0.5 * occluder.length);
    double za = lane_z[la], zb = lane_z[lb];
    double x1c = (q * (za - vc.e) - d1) / (1 - q * slope);
    double z1c = za + slope * x1c - vc.e;
    double x2c = q * (zb - vc.e) / (1 - q * slope);
    double z2c = zb + slope * x2c - vc.e;
    if (z1c < 4 || z2c < z1c * 1.5) return false;
    double core_len = occluder.core_x1 - occluder.core_x0;
    double m = 0.5 * (f * core_len / z1c - f * occludee.length / z2c) - margin;
    if (m < 2.0) return false;
    // Vertical: the occludee's box must lie inside the cargo box's rows.
    double bottom2 = f * kCamHeight / z2c, top2 = f * (kCamHeight - occludee.height) / z2c;
    double core_bottom = f * (kCamHeight - occluder.core_y0) / z1c;
    double core_top = f * (kCamHeight - occluder.core_y1) / z1c;
    if (bottom2 > core_bottom - margin || top2 < core_top + margin) return false;
    double s = m / (0.5 * K);
    double sigma = r.chance(0.5) ? 1 : -1;
    double x1n = x1c + occluder.v;
    double z1n = za + slope * x1n - vn.e;
    double ratio2n = (x1n + d1) / z1n + sigma * s / f;
    double x2n = ratio2n * (zb - vn.e) / (1 - ratio2n * slope);
    double v2 = x2n - x2c;
    if (std::abs(v2) < 0.3 || std::abs(v2) > 2.4) return false;
    occluder.x0 = x1c - occluder.v * tc;
    occludee.v = v2;
    occludee.x0 = x2c - v2 * tc;
    return true;
  }

  // Vehicles of one lane, spaced along it, covering every position that is visible at some frame.
  void fill_lane(Rng& r, int lane, double speed_signed, const Vehicle* anchor,
                 std::vector<Vehicle>& out) const {
    double z = lane_z[lane];
    double R =
        (z + std::abs(slope) * 60) * (0.5 * W + yaw_amp + std::abs(yaw_drift) * M + 0.05 * W) / f +
        12;
    double travel = std::abs(speed_signed) * std::max(0, M - 1);
    int dir = speed_signed >= 0 ? 1 : -1;
    double lo = dir > 0 ? -R - travel : -R, hi = dir > 0 ? R : R + travel;
    Vehicle first;
    if (anchor) {
      first = *anchor;
    } else {
      first = make_vehicle(r, random_class(r));
      first.lane = lane;
      first.v = speed_signed;
      first.x0 = r.uniform(lo, hi);
    }
    double mean_gap = r.uniform(8, 30);
    auto gap = [&] { return 3.0 + r.exponential(mean_gap); };
    // Downstream (ahead of the anchor), then upstream.
    for (int side = -1; side <= 1; side += 2) {
      Vehicle prev = first;
      for (int n = 0; n < 100000; ++n) {
        Vehicle v = make_vehicle(r, random_class(r));
        v.lane = lane;
        v.v = speed_signed;
        v.x0 = prev.x0 + side * (0.5 * prev.length + gap() + 0.5 * v.length);
        if (v.x0 < lo - 20 || v.x0 > hi + 20) break;
        out.push_back(v);
        prev = v;
      }
    }
    if (!anchor) out.push_back(first);
  }

  void plan_traffic(Rng& r) {
    const int kAttempts = 200;
    for (int attempt = 0; attempt < kAttempts; ++attempt) {
      std::vector<Vehicle> all;
      Vehicle occluder, occludee;
      bool want_event = M >= 3;
      int K = 0, ts = 0;
      if (want_event) {
        K = std::min(r.uniform_int(1, 3), M - 2);
        int lo = std::max(1, (M - K) / 4), hi = std::min(M - 1 - K, (3 * (M - K)) / 4 + 1);
        if (lo > hi) lo = hi = std::max(1, std::min(M - 1 - K, lo));
        ts = r.uniform_int(lo, hi);
        if (!plan_event(r, K, ts, occluder, occludee)) continue;
      }
      double speeds[kLanes];
      int base_dir = r.chance(0.5) ? 1 : -1;
      for (int k = 0; k < kLanes; ++k)
        speeds[k] = (k < 2 ? base_dir : -base_dir) * r.uniform(0.45, 1.5);
      if (want_event) {
        speeds[occluder.lane] = occluder.v;
        speeds[occludee.lane] = occludee.v;
      }
      // The event vehicles go first so they get the lowest slots; ids are reassigned below.
      if (want_event) {
        all.push_back(occluder);
        all.push_back(occludee);
      }
      for (int k = 0; k < kLanes; ++k) {
        const Vehicle* anchor = nullptr;
        if (want_event && k == occluder.lane) anchor = &occluder;
        if (want_event && k == occludee.lane) anchor = &occludee;
        fill_lane(r, k, speeds[k], anchor, all);
      }
      // Keep vehicles that are on the image at some frame; drop traffic that would be in front of
      // the occludee around the event (it must be seen before and after it hides).
      std::vector<Vehicle> kept;
      std::vector<int> first_frame;
      for (size_t i = 0; i < all.size(); ++i) {
        const Vehicle& v = all[i];
        bool is_event = want_event && i < 2;
        int first = -1;
        bool blocks = false;
        for (int t = 0; t < M; ++t) {
          View vw = view(t);
          Placement p = place(v, t, vw);
          if (!p.in_front || !on_image(p.box)) continue;
          if (first < 0) first = t;
          if (!is_event && want_event && t >= ts - 1 && t <= ts + K) {
            Placement o = place(all[1], t, vw);
            cv::Rect2d ob(o.box.x - 2, o.box.y - 2, o.box.width + 4, o.box.height + 4);
            if ((p.box & ob).area() > 0 && p.zc < o.zc + 0.5) blocks = true;
          }
          if (!is_event && !want_event) break;
          if (!is_event && t > ts + K) break;
        }
        if (first < 0 || blocks) {
          if (is_event)
            first = std::max(first, 0);  // event vehicles are always kept
          else
            continue;
        }
        kept.push_back(v);
        first_frame.push_back(first);
      }
      // Track ids in order of first appearance, then by image position at that frame.
      std::vector<size_t> order(kept.size());
      for (size_t i = 0; i < order.size(); ++i) order[i] = i;
      auto cx_at = [&](size_t i) {
        Placement p = place(kept[i], first_frame[i], view(first_frame[i]));
        return p.cx;
      };
      std::vector<double> cx(kept.size());
      for (size_t i = 0; i < kept.size(); ++i) cx[i] = cx_at(i);
      std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
        if (first_frame[a] != first_frame[b]) return first_frame[a] < first_frame[b];
        return cx[a] < cx[b];
      });
      vehicles.clear();
      int id_occluder = -1, id_occludee = -1;
      for (size_t rank = 0; rank < order.size(); ++rank) {
        Vehicle v = kept[order[rank]];
        v.track_id = static_cast<int>(rank);
        if (want_event && order[rank] == 0) id_occluder = v.track_id;
        if (want_event && order[rank] == 1) id_occludee = v.track_id;
        vehicles.push_back(std::move(v));
      }
      if (vehicles.size() > 65534)
        throw Error("synth: too many tracks in sequence " + scene_name(index));
      if (want_event) {
        occlusion = {id_occludee, id_occluder, ts, K};
        if (!verify_event()) continue;
        has_occlusion = true;
      }
      tracks.clear();
      for (const Vehicle& v : vehicles) {
        SynthTrack t;
        t.track_id = v.track_id;
        t.class_id = v.class_id;
        t.label = classes()[v.class_id].name;
        t.model = v.model;
        t.color = v.color_name;
        tracks.push_back(t);
      }
      return;
    }
    throw Error("synth: could not plan a full occlusion for " + scene_name(index) + " at " +
                std::to_string(W) + "x" + std::to_string(H) + " (image too small?)");
  }

  // Renders the frames around the planned occlusion and checks it really happens.
  bool verify_event() const {
    const SynthOcclusion& o = occlusion;
    for (int t = o.first_hidden_frame - 1; t <= o.first_hidden_frame + o.hidden_frames; ++t) {
      SynthFrame fr = render(t, /*labels_only=*/true);
      bool hidden = t >= o.first_hidden_frame && t < o.first_hidden_frame + o.hidden_frames;
      int visible = 0;
      bool inside = false;
      for (const SynthObject& obj : fr.objects) {
        if (obj.track_id != o.track_id) continue;
        visible = obj.visible_pixels;
        inside = obj.box.x >= 0 && obj.box.y >= 0 && obj.box.x + obj.box.width <= W &&
                 obj.box.y + obj.box.height <= H;
      }
      if (hidden && (visible != 0 || !inside)) return false;
      if (!hidden && visible < 3) return false;
    }
    return true;
  }

  // -- rendering
  // -----------------------------------------------------------------------------------
  void draw_prim(Canvas& c, const View& v, const Prim& p) const {
    if (p.is_ellipse) {
      double zc = p.center.z - v.e;
      if (zc <= kMinDepth) return;
      c.ellipse(project(v, p.center), p.rx * f / zc, p.ry * f / zc, p.color, p.class_id, 0,
                p.label);
      return;
    }
    // Clip the polygon to Zc >= kMinDepth (Sutherland-Hodgman on one plane), then project.
    std::vector<cv::Point2d> out;
    out.reserve(p.pts.size() + 2);
    size_t n = p.pts.size();
    double zmin = kMinDepth + v.e;
    for (size_t i = 0; i < n; ++i) {
      const cv::Point3d& a = p.pts[i];
      const cv::Point3d& b = p.pts[(i + 1) % n];
      bool ina = a.z >= zmin, inb = b.z >= zmin;
      if (ina) out.push_back(project(v, a));
      if (ina != inb) {
        double t = (zmin - a.z) / (b.z - a.z);
        out.push_back(project(v, a + (b - a) * t));
      }
    }
    if (!p.label) {  // skip sub-pixel details
      double x0 = 1e30, x1 = -1e30, y0 = 1e30, y1 = -1e30;
      for (auto& q : out) {
        x0 = std::min(x0, q.x), x1 = std::max(x1, q.x), y0 = std::min(y0, q.y),
        y1 = std::max(y1, q.y);
      }
      if (x1 - x0 < 0.7 && y1 - y0 < 0.7) return;
      if (x1 < 0 || x0 >= W || y1 < 0 || y0 >= H) return;
    }
    c.poly(out, p.color, p.class_id, 0, p.label);
  }

  void draw_vehicle(Canvas& c, const Vehicle& veh, const Placement& p, bool labels_only) const {
    cv::Scalar fog_haze = haze;
    double fog = 1.0 - std::exp(-p.zc / fog_distance);
    int id = veh.track_id + 1;
    double dir = veh.dir();
    auto map = [&](const cv::Point2d& q) {
      return cv::Point2d(p.cx + dir * (q.x - 0.5 * veh.length) * p.scale, p.yg - q.y * p.scale);
    };
    std::vector<cv::Point2d> pts;
    for (const Part& part : veh.parts) {
      if (labels_only && !part.label) continue;
      cv::Scalar col = mix(part.color, fog_haze, fog);
      if (part.is_circle) {
        c.ellipse(map(part.center), part.r * p.scale, part.r * p.scale, col, veh.class_id, id,
                  part.label);
      } else {
        pts.resize(part.pts.size());
        for (size_t i = 0; i < pts.size(); ++i) pts[i] = map(part.pts[i]);
        c.poly(pts, col, veh.class_id, id, part.label);
      }
    }
  }

  SynthFrame render(int t, bool labels_only) const {
    View v = view(t);
    Canvas c;
    c.rgb.create(H, W, CV_8UC3);
    c.cls.create(H, W, CV_8UC1);
    c.inst = cv::Mat::zeros(H, W, CV_32SC1);
    int horizon = std::clamp(static_cast<int>(std::ceil(v.yh)), 0, H);
    c.cls.rowRange(0, horizon).setTo(kSky);
    c.cls.rowRange(horizon, H).setTo(kTerrain);
    if (!labels_only) {
      for (int y = 0; y < horizon; ++y) {
        double a = std::pow(std::clamp(y / std::max(1.0, v.yh), 0.0, 1.0), 1.5);
        c.rgb.row(y).setTo(mix(sky_top, sky_horizon, a));
      }
      c.rgb.rowRange(horizon, H).setTo(terrain_color);
      for (size_t i = 0; i < clouds.size(); ++i) {
        cv::Point2d ctr(v.xv + clouds[i].first.x, clouds[i].first.y + (v.yh - cy0));
        c.ellipse(ctr, clouds[i].second.x, clouds[i].second.y, cloud_colors[i], kSky, 0, false);
      }
    }
    for (const Prim& p : ground)
      if (p.label || !labels_only) draw_prim(c, v, p);

    // Stuff groups and vehicles, far to near. Ties keep stuff first.
    struct Item {
      double depth;
      int kind;  // 0 group, 1 vehicle
      size_t index;
      Placement place;
    };
    std::vector<Item> items;
    items.reserve(groups.size() + 16);
    for (size_t i = 0; i < groups.size(); ++i) items.push_back({groups[i].depth - v.e, 0, i, {}});
    SynthFrame fr;
    for (size_t i = 0; i < vehicles.size(); ++i) {
      Placement p = place(vehicles[i], t, v);
      if (!p.in_front || !on_image(p.box)) continue;
      items.push_back({p.zc, 1, i, p});
    }
    std::stable_sort(items.begin(), items.end(), [](const Item& a, const Item& b) {
      if (a.depth != b.depth) return a.depth > b.depth;
      return a.kind < b.kind;
    });
    for (const Item& it : items) {
      if (it.kind == 0) {
        for (const Prim& p : groups[it.index].prims)
          if (p.label || !labels_only) draw_prim(c, v, p);
      } else {
        const Vehicle& veh = vehicles[it.index];
        draw_vehicle(c, veh, it.place, labels_only);
        SynthObject o;
        o.track_id = veh.track_id;
        o.class_id = veh.class_id;
        o.box = cv::Rect2f(it.place.box);
        o.depth = static_cast<float>(it.place.zc);
        fr.objects.push_back(o);
      }
    }
    // Visible pixels per track.
    std::vector<int> counts(vehicles.size() + 2, 0);
    for (int y = 0; y < H; ++y) {
      const int32_t* row = c.inst.ptr<int32_t>(y);
      for (int x = 0; x < W; ++x)
        if (row[x] > 0) ++counts[row[x]];
    }
    for (SynthObject& o : fr.objects) o.visible_pixels = counts[o.track_id + 1];
    std::sort(fr.objects.begin(), fr.objects.end(),
              [](const SynthObject& a, const SynthObject& b) { return a.track_id < b.track_id; });
    if (!labels_only) shade(c, t, v);
    fr.rgb = c.rgb;
    fr.class_map = c.cls;
    fr.instance_map = c.inst;
    return fr;
  }

  // Texture, lighting and sensor noise on the rgb; then a light blur (the labels stay hard).
  void shade(Canvas& c, int t, const View& v) const {
    Rng fr(splitmix64(seq_seed ^ (0xF00Dull + static_cast<uint64_t>(t) * 0x9E3779B97F4A7C15ull)));
    int nox = fr.uniform_int(0, 15), noy = fr.uniform_int(0, 15);
    int tox = std::clamp(static_cast<int>(std::lround(tex_pad - (v.xv - cx0))), 0, 2 * tex_pad);
    double light = brightness * (1.0 + flicker_amp * std::sin(2 * kPi * t / flicker_period));
    float g[3];
    for (int k = 0; k < 3; ++k) g[k] = static_cast<float>(light * gain[k]);
    for (int y = 0; y < H; ++y) {
      uint8_t* px = c.rgb.ptr<uint8_t>(y);
      const uint8_t* cl = c.cls.ptr<uint8_t>(y);
      const float* tx = texture.ptr<float>(y) + tox;
      const int16_t* nz = noise.ptr<int16_t>(y + noy) + 3 * nox;
      for (int x = 0; x < W; ++x) {
        float m = 1.0f + class_texture[cl[x]] * tx[x];
        for (int k = 0; k < 3; ++k) {
          float val = px[3 * x + k] * g[k] * m + nz[3 * x + k];
          px[3 * x + k] = static_cast<uint8_t>(std::clamp(val + 0.5f, 0.0f, 255.0f));
        }
      }
    }
    cv::GaussianBlur(c.rgb, c.rgb, cv::Size(3, 3), 0.6);
  }
};

// -------------------------------------------------------------------------------------------------------

void validate_options(const SynthOptions& o) {
  if (o.sequences < 1 || o.sequences > 9999)
    throw Error("synth: --sequences must be in 1..9999 (got " + std::to_string(o.sequences) + ")");
  if (o.frames < 1 || o.frames > 100000)
    throw Error("synth: --frames must be in 1..100000 (got " + std::to_string(o.frames) + ")");
  if (o.width < 128 || o.height < 40 || o.width > 8192 || o.height > 8192)
    throw Error("synth: --size must be at least 128x40 and at most 8192x8192 (got " +
                std::to_string(o.width) + "x" + std::to_string(o.height) + ")");
}

cv::Size parse_size(const std::string& text) {
  auto bad = [&] {
    return Error("synth: bad --size '" + text + "' (expected WIDTHxHEIGHT, e.g. 1242x375)");
  };
  size_t xpos = text.find_first_of("xX");
  if (xpos == std::string::npos || xpos == 0 || xpos + 1 >= text.size()) throw bad();
  auto parse = [&](const std::string& s) {
    if (s.empty() || s.size() > 6) throw bad();
    for (char ch : s)
      if (ch < '0' || ch > '9') throw bad();
    return std::stoi(s);
  };
  return cv::Size(parse(text.substr(0, xpos)), parse(text.substr(xpos + 1)));
}

SynthSequence::SynthSequence(const SynthOptions& options, int index)
    : impl_(std::make_unique<Impl>()) {
  if (index < 0) throw Error("synth: negative sequence index");
  impl_->init(options, index);
}
SynthSequence::~SynthSequence() = default;
SynthSequence::SynthSequence(SynthSequence&&) noexcept = default;
SynthSequence& SynthSequence::operator=(SynthSequence&&) noexcept = default;
int SynthSequence::num_frames() const { return impl_->M; }
cv::Size SynthSequence::size() const { return cv::Size(impl_->W, impl_->H); }
const std::vector<SynthTrack>& SynthSequence::tracks() const { return impl_->tracks; }
bool SynthSequence::has_planned_occlusion() const { return impl_->has_occlusion; }
const SynthOcclusion& SynthSequence::planned_occlusion() const { return impl_->occlusion; }
SynthFrame SynthSequence::render(int frame) const {
  if (frame < 0 || frame >= impl_->M)
    throw Error("synth: frame " + std::to_string(frame) + " out of range 0.." +
                std::to_string(impl_->M - 1));
  return impl_->render(frame, false);
}

std::string colors_txt() {
  std::ostringstream s;
  s << "Category r g b\n";
  for (const ClassInfo& c : classes())
    s << c.name << ' ' << int(c.r) << ' ' << int(c.g) << ' ' << int(c.b) << '\n';
  s << "Undefined 0 0 0\n";
  return s.str();
}

std::string info_txt(const std::vector<SynthTrack>& tracks) {
  std::ostringstream s;
  s << "trackID label model color\n";
  for (const SynthTrack& t : tracks)
    s << t.track_id << ' ' << t.label << ' ' << t.model << ' ' << t.color << '\n';
  return s.str();
}

cv::Mat class_map_to_color(const cv::Mat& class_map) {
  if (class_map.type() != CV_8UC1) throw Error("synth: class map must be CV_8UC1");
  cv::Mat lut(1, 256, CV_8UC3, cv::Scalar(0, 0, 0));
  for (int i = 0; i < kNumClasses; ++i) {
    const ClassInfo& c = classes()[i];
    lut.at<cv::Vec3b>(0, i) = cv::Vec3b(c.b, c.g, c.r);
  }
  cv::Mat three, out;
  cv::cvtColor(class_map, three, cv::COLOR_GRAY2BGR);
  cv::LUT(three, lut, out);
  return out;
}

std::string scene_name(int index) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "Scene%02d", index + 1);
  return buf;
}

namespace {

void write_atomic(const fs::path& path, const char* data, size_t size) {
  util::write_file_atomic(path.string(), data, size);
}
void write_atomic(const fs::path& path, const std::string& text) {
  write_atomic(path, text.data(), text.size());
}
void write_image(const fs::path& path, const cv::Mat& img, const std::vector<int>& params) {
  std::vector<uchar> buf;
  if (!cv::imencode(path.extension().string(), img, buf, params))
    throw Error("synth: cannot encode '" + path.string() + "'");
  write_atomic(path, reinterpret_cast<const char*>(buf.data()), buf.size());
}
void make_dirs(const fs::path& p) {
  std::error_code ec;
  fs::create_directories(p, ec);
  if (ec || !fs::is_directory(p))
    throw Error("synth: cannot create output directory '" + p.string() + "'" +
                (ec ? ": " + ec.message() : ""));
}

}  // namespace

SynthStats write_synthetic_dataset(const std::string& out_dir, const SynthOptions& options) {
  validate_options(options);
  if (out_dir.empty()) throw Error("synth: --out is empty");
  using Clock = std::chrono::steady_clock;
  auto t_start = Clock::now();
  std::clock_t c_start = std::clock();
  SynthStats stats;
  const std::vector<int> jpg = {cv::IMWRITE_JPEG_QUALITY, 95};
  const std::vector<int> png = {cv::IMWRITE_PNG_COMPRESSION, 1};
  make_dirs(out_dir);
  for (int s = 0; s < options.sequences; ++s) {
    SynthSequence seq(options, s);
    fs::path clone = fs::path(out_dir) / scene_name(s) / "clone";
    fs::path rgb_dir = clone / "frames" / "rgb" / "Camera_0";
    fs::path cls_dir = clone / "frames" / "classSegmentation" / "Camera_0";
    fs::path ins_dir = clone / "frames" / "instanceSegmentation" / "Camera_0";
    for (const fs::path& d : {rgb_dir, cls_dir, ins_dir, clone / "textgt"}) make_dirs(d);
    write_atomic(clone / "colors.txt", colors_txt());
    write_atomic(clone / "textgt" / "info.txt", info_txt(seq.tracks()));
    bool wide = seq.tracks().size() > 255;  // values are trackID + 1
    for (int t = 0; t < seq.num_frames(); ++t) {
      auto t0 = Clock::now();
      SynthFrame fr = seq.render(t);
      stats.render_seconds += std::chrono::duration<double>(Clock::now() - t0).count();
      char name[64];
      std::snprintf(name, sizeof name, "rgb_%05d.%s", t, options.png ? "png" : "jpg");
      write_image(rgb_dir / name, fr.rgb, options.png ? png : jpg);
      std::snprintf(name, sizeof name, "classgt_%05d.png", t);
      write_image(cls_dir / name, class_map_to_color(fr.class_map), png);
      cv::Mat ins;
      fr.instance_map.convertTo(ins, wide ? CV_16U : CV_8U);
      std::snprintf(name, sizeof name, "instancegt_%05d.png", t);
      write_image(ins_dir / name, ins, png);
      ++stats.frames;
    }
    ++stats.sequences;
  }
  stats.total_seconds = std::chrono::duration<double>(Clock::now() - t_start).count();
  stats.cpu_seconds = static_cast<double>(std::clock() - c_start) / CLOCKS_PER_SEC;
  return stats;
}

}  // namespace mopt::synth
