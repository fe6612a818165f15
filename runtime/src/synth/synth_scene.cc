// The camera generator: the camera model and the scene layout (road, stuff, appearance, textures).

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "mopt/error.h"
#include "synth/synth_internal.h"

namespace mopt::synth {

View SynthSequence::Impl::view(double t) const {
  View v;
  v.e = ego_speed * t;
  v.xv = cx0 + yaw_amp * std::sin(2 * kPi * t / yaw_period + yaw_phase) + yaw_drift * t;
  v.yh = cy0 + pitch_amp * std::sin(2 * kPi * t / pitch_period + pitch_phase);
  return v;
}

cv::Point2d SynthSequence::Impl::project(const View& v, const cv::Point3d& p) const {
  double zc = p.z - v.e;
  return {v.xv + f * p.x / zc, v.yh + f * (kCamHeight - p.y) / zc};
}

Placement SynthSequence::Impl::place(const Vehicle& veh, double t, const View& v) const {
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

bool SynthSequence::Impl::on_image(const cv::Rect2d& b) const {
  return b.x + b.width > 0 && b.x < W && b.y + b.height > 0 && b.y < H;
}

void SynthSequence::Impl::init(const SynthOptions& options, int idx) {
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

void SynthSequence::Impl::build_layout(Rng& r) {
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

void SynthSequence::Impl::build_appearance(Rng& r) {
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

cv::Scalar SynthSequence::Impl::fogged(const cv::Scalar& c, double depth) const {
  return mix(c, haze, 1.0 - std::exp(-std::max(0.0, depth) / fog_distance));
}

Prim SynthSequence::Impl::ground_quad(double x0, double z0, double x1, double z1, double x2,
                                      double z2, double x3, double z3, const cv::Scalar& c,
                                      uint8_t cls, bool label) {
  Prim p;
  p.pts = {{x0, 0, z0}, {x1, 0, z1}, {x2, 0, z2}, {x3, 0, z3}};
  p.color = c;
  p.class_id = cls;
  p.label = label;
  return p;
}

Prim SynthSequence::Impl::wall(double xa, double za, double xb, double zb, double y0, double y1,
                               const cv::Scalar& c, uint8_t cls, bool label) {
  Prim p;
  p.pts = {{xa, y0, za}, {xb, y0, zb}, {xb, y1, zb}, {xa, y1, za}};
  p.color = c;
  p.class_id = cls;
  p.label = label;
  return p;
}

Prim SynthSequence::Impl::blob(double x, double y, double z, double rx, double ry,
                               const cv::Scalar& c, uint8_t cls, bool label) {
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

void SynthSequence::Impl::add_pole(Group& g, Rng& r, double x, double z, double height, bool lamp) {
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

void SynthSequence::Impl::add_sign(Group& g, Rng& r, double x, double z, double y) {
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
    g.prims.push_back(wall(x - s, z, x + s, z, y - 0.7 * s, y + 0.7 * s, face, kTrafficSign, true));
    g.prims.push_back(wall(x - 0.6 * s, z, x + 0.6 * s, z, y - 0.15 * s, y + 0.15 * s, inner,
                           kTrafficSign, false));
  }
}

void SynthSequence::Impl::add_traffic_light(Group& g, Rng& r, double x, double z) {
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

void SynthSequence::Impl::add_guard_rail(Group& g, Rng& r, double xa, double za, double xb,
                                         double zb) {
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

void SynthSequence::Impl::add_tree(Group& g, Rng& r, double x, double z) {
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

void SynthSequence::Impl::add_hedge(Group& g, Rng& r, double xa, double xb, double z) {
  double h = r.uniform(0.8, 1.5);
  cv::Scalar c = fogged(jitter(r, rgb(70, 135, 45), 0.15), z);
  g.prims.push_back(wall(xa, z, xb, z, 0, h, c, kVegetation, true));
  for (double x = xa + 0.5; x < xb - 0.3; x += r.uniform(0.8, 1.6))
    g.prims.push_back(
        blob(x, h, z, r.uniform(0.4, 0.8), r.uniform(0.2, 0.4), c, kVegetation, true));
}

void SynthSequence::Impl::add_building(Group& g, Rng& r, double xa, double xb, double z) {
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

void SynthSequence::Impl::build_stuff(Rng& r) {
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
                                 cross_z(cross_near, xi), c, grass ? kVegetation : kTerrain, true));
    if (r.chance(0.5)) {  // far-side lawn between the cross street and the buildings
      double xa = s * (road_half + 1.5);
      cv::Scalar lc = fogged(jitter(r, rgb(85, 135, 55), 0.12), cross_far + 3);
      double z0 = cross_far + 1.0, z1 = cross_far + r.uniform(2.5, 4.5);
      ground.push_back(ground_quad(xa, cross_z(z0, xa), xo, cross_z(z0, xo), xo, cross_z(z1, xo),
                                   xa, cross_z(z1, xa), lc, kVegetation, true));
    }
  }
  ground.push_back(ground_quad(-120, cross_z(cross_near, -120), 120, cross_z(cross_near, 120), 120,
                               cross_z(cross_far, 120), -120, cross_z(cross_far, -120), road, kRoad,
                               true));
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

void SynthSequence::Impl::build_textures(Rng& r) {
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

}  // namespace mopt::synth
