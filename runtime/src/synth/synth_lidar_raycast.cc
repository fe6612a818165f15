// LiDAR synth: per-scan geometry (things posed at time t, everything moved into the sensor frame),
// analytic ray intersection, azimuth-sector culling and the sensor model (see synth_lidar.h).
#include <omp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>

#include "synth/synth_lidar_internal.h"

namespace mopt::synth::lidar {

namespace {

constexpr int kSectors = 720;         // 0.5 deg azimuth sectors for culling
constexpr float kEps = 1e-3f;         // hits closer than this to the origin are ignored
constexpr double kDropout = 0.025;    // rays lost at random
constexpr double kRangeSigma = 0.02;  // metres
constexpr double kRemSigma = 0.03;

// Sensor-frame transform of a world primitive for the ego pose (cx, cy relative to the ego).
struct Frame {
  double ex, ey, c, s;
};
inline void to_sensor(const Frame& f, Prim& p, double wx, double wy) {
  const double dx = wx - f.ex, dy = wy - f.ey;
  p.cx = static_cast<float>(f.c * dx + f.s * dy);
  p.cy = static_cast<float>(-f.s * dx + f.c * dy);
  const float c = p.cos_yaw, s = p.sin_yaw, fc = static_cast<float>(f.c),
              fs = static_cast<float>(f.s);
  p.cos_yaw = c * fc + s * fs;
  p.sin_yaw = s * fc - c * fs;
}

bool on_kerb(const Layout& L, double x, double y) {
  for (const Crossing& c : L.crossings)
    if (std::fabs(x - c.xc) < c.half) return false;  // walking over the side street
  return std::fabs(y) > std::min(L.half[0], L.half[1]);
}

// The parts of one thing at pose `p` (world), all with the thing's class and instance id.
void thing_parts(const Scene& sc, const Agent& a, const Pose2& p, double walked,
                 std::vector<Prim>& out) {
  const double c = std::cos(p.yaw), s = std::sin(p.yaw);
  const uint16_t sem = a.kind == Kind::kCar      ? kLidarCar
                       : a.kind == Kind::kTruck  ? kLidarTruck
                       : a.kind == Kind::kPerson ? kLidarPerson
                                                 : kLidarBicyclist;
  const double L = a.length, W = a.width, H = a.height;
  // Box centred `fwd` ahead and `left` beside the thing's origin.
  auto box = [&](double fwd, double left, double z0, double z1, double len, double wid, float rem) {
    Prim q = make_box(sem, rem, p.x + c * fwd - s * left, p.y + s * fwd + c * left, z0, z1, len,
                      wid, p.yaw);
    q.inst = a.inst;
    out.push_back(q);
  };
  auto ell = [&](double fwd, double z, double rx, double ry, double rz, float rem) {
    Prim q = make_ellipsoid(sem, rem, p.x + c * fwd, p.y + s * fwd, z, rx, ry, rz, p.yaw);
    q.inst = a.inst;
    out.push_back(q);
  };
  switch (a.kind) {
    case Kind::kCar: {
      const double belt = 0.28 + 0.5 * (H - 0.28);
      box(0, 0, 0.28, belt, L, W, a.remission);
      box(-0.05 * L + (a.shape - 0.5) * 0.2 * L, 0, belt, H, L * (0.45 + 0.1 * a.shape), 0.92 * W,
          0.08f);  // glass returns little
      for (int i = 0; i < 4; ++i)
        box((i < 2 ? 1 : -1) * (0.5 * L - 0.75), (i % 2 ? 1 : -1) * (0.5 * W - 0.11), 0.0, 0.62,
            0.62, 0.22, 0.05f);
      break;
    }
    case Kind::kTruck: {
      const double cab = 2.2, cargo = L - cab - 0.3;
      box(0.5 * L - 0.5 * cab, 0, 0.45, 0.45 + 0.8 * H, cab, W, a.remission);
      box(-0.5 * L + 0.5 * cargo, 0, 1.0, H, cargo, W, std::min(1.0f, a.remission + 0.1f));
      box(-0.5 * cab, 0, 0.45, 1.0, L - cab, 0.8 * W, 0.1f);   // chassis
      box(0.5 * L - 1.1, 0, 0.0, 0.95, 1.0, 0.98 * W, 0.05f);  // front axle and wheels
      box(-0.5 * L + 0.3 * cargo, 0, 0.0, 0.95, 1.8, 0.98 * W, 0.05f);
      break;
    }
    case Kind::kPerson: {
      const double z0 = on_kerb(sc.layout, p.x, p.y) ? sc.layout.kerb : 0.0;
      const double swing = a.v > 0 ? 0.12 * std::sin(walked / 0.7 * kPi) : 0.0;
      const double head = 0.06 * H;
      for (int leg = -1; leg <= 1; leg += 2)
        box(leg * swing, leg * 0.1, z0, z0 + 0.47 * H, 0.18, 0.16, a.remission);
      box(0, 0, z0 + 0.47 * H, z0 + H - 2.2 * head, 0.26, 0.42, a.remission);
      ell(0.02, z0 + H - head, head, head, head, 0.3f);
      break;
    }
    case Kind::kBicyclist: {
      for (int w = -1; w <= 1; w += 2) ell(w * 0.55, 0.35, 0.34, 0.03, 0.34, 0.25f);  // wheels
      box(0, 0, 0.35, 0.95, 1.0, 0.06, 0.35f);                                        // frame
      box(-0.1, 0, 0.45, 1.05, 0.3, 0.32, a.remission);                               // legs
      box(-0.05, 0, 1.05, H - 0.24, 0.35, 0.4, a.remission);                          // torso
      ell(0.05, H - 0.11, 0.11, 0.11, 0.11, 0.3f);                                    // head
      break;
    }
  }
}

// Ray (origin o, unit direction d) against a primitive: the hit distance in (kEps, tmax) and the
// unit normal there, or false.
inline bool intersect(const Prim& p, const float o[3], const float d[3], float tmax, float& t,
                      float n[3]) {
  const float px = o[0] - p.cx, py = o[1] - p.cy, pz = o[2] - p.cz;
  if (p.shape == Shape::kCylinder) {
    const float r = p.hx;
    float best = tmax;
    int face = -1;
    const float a = d[0] * d[0] + d[1] * d[1], b = px * d[0] + py * d[1],
                c = px * px + py * py - r * r;
    if (a > 1e-12f) {
      const float disc = b * b - a * c;
      if (disc >= 0) {
        const float t1 = (-b - std::sqrt(disc)) / a;
        if (t1 > kEps && t1 < best && std::fabs(pz + t1 * d[2]) <= p.hz) best = t1, face = 0;
      }
    }
    if (d[2] != 0) {
      for (int cap = -1; cap <= 1; cap += 2) {
        const float tc = (cap * p.hz - pz) / d[2];
        if (tc > kEps && tc < best) {
          const float qx = px + tc * d[0], qy = py + tc * d[1];
          if (qx * qx + qy * qy <= r * r) best = tc, face = cap == 1 ? 1 : 2;
        }
      }
    }
    if (face < 0) return false;
    t = best;
    if (face == 0) {
      n[0] = (px + t * d[0]) / r, n[1] = (py + t * d[1]) / r, n[2] = 0;
    } else {
      n[0] = n[1] = 0, n[2] = face == 1 ? 1.0f : -1.0f;
    }
    return true;
  }
  // Box and ellipsoid: into the primitive's yawed frame.
  const float cy = p.cos_yaw, sy = p.sin_yaw;
  const float l[3] = {cy * px + sy * py, -sy * px + cy * py, pz};
  const float ld[3] = {cy * d[0] + sy * d[1], -sy * d[0] + cy * d[1], d[2]};
  const float h[3] = {p.hx, p.hy, p.hz};
  float ln[3] = {0, 0, 0};
  if (p.shape == Shape::kBox) {
    float tnear = -1e30f, tfar = 1e30f;
    int axis = -1;
    for (int k = 0; k < 3; ++k) {
      if (std::fabs(ld[k]) < 1e-12f) {
        if (std::fabs(l[k]) > h[k]) return false;
        continue;
      }
      const float inv = 1.0f / ld[k];
      float t0 = (-h[k] - l[k]) * inv, t1 = (h[k] - l[k]) * inv;
      if (t0 > t1) std::swap(t0, t1);
      if (t0 > tnear) tnear = t0, axis = k;
      tfar = std::min(tfar, t1);
      if (tnear > tfar) return false;
    }
    if (axis < 0 || tnear <= kEps || tnear >= tmax) return false;
    t = tnear;
    ln[axis] = ld[axis] > 0 ? -1.0f : 1.0f;
  } else {
    const float q[3] = {l[0] / h[0], l[1] / h[1], l[2] / h[2]};
    const float e[3] = {ld[0] / h[0], ld[1] / h[1], ld[2] / h[2]};
    const float a = e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
    const float b = q[0] * e[0] + q[1] * e[1] + q[2] * e[2];
    const float c = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] - 1.0f;
    const float disc = b * b - a * c;
    if (disc < 0) return false;
    const float t1 = (-b - std::sqrt(disc)) / a;
    if (t1 <= kEps || t1 >= tmax) return false;
    t = t1;
    float len = 0;
    for (int k = 0; k < 3; ++k) {
      ln[k] = (q[k] + t * e[k]) / h[k];
      len += ln[k] * ln[k];
    }
    len = 1.0f / std::sqrt(std::max(len, 1e-20f));
    for (float& v : ln) v *= len;
  }
  n[0] = cy * ln[0] - sy * ln[1];
  n[1] = sy * ln[0] + cy * ln[1];
  n[2] = ln[2];
  return true;
}

struct Ray {
  float ce, se, ca, sa;
  int sector;
};
// Beam directions, fixed for the sensor: elevation per beam, azimuth per (beam, column) with a
// small per-beam offset (the beams of a real sensor are not perfectly aligned).
const std::vector<Ray>& ray_table() {
  static const std::vector<Ray> table = [] {
    std::vector<Ray> t(static_cast<size_t>(kLidarBeams) * kLidarColumns);
    for (int b = 0; b < kLidarBeams; ++b) {
      const double e = lidar_beam_elevation_deg(b) * kPi / 180.0;
      const double off = (unit(mix64(0xBEA40000ull + b)) - 0.5) * 0.004;  // +-0.11 deg
      for (int col = 0; col < kLidarColumns; ++col) {
        double az = 2 * kPi * (col + 0.5) / kLidarColumns + off;
        az = std::fmod(az + 2 * kPi, 2 * kPi);
        t[static_cast<size_t>(b) * kLidarColumns + col] = {
            static_cast<float>(std::cos(e)), static_cast<float>(std::sin(e)),
            static_cast<float>(std::cos(az)), static_cast<float>(std::sin(az)),
            std::min(kSectors - 1, static_cast<int>(az / (2 * kPi) * kSectors))};
      }
    }
    return t;
  }();
  return table;
}

// Near-Gaussian (sum of four 16-bit uniforms, unit variance) from one hash: no transcendental
// functions per ray.
inline double gauss(uint64_t h) {
  const double sum =
      static_cast<double>((h & 0xFFFF) + ((h >> 16) & 0xFFFF) + ((h >> 32) & 0xFFFF) + (h >> 48)) /
      65536.0;
  return (sum - 2.0) * 1.7320508075688772;
}

struct Entry {
  float near;  // ground-plane distance from the sensor to the primitive's bounding circle
  int index;
};

}  // namespace

void classify_ground(const Layout& L, double x, double y, uint16_t& sem, float& rem) {
  const Crossing* cross = nullptr;
  for (const Crossing& c : L.crossings)
    if (std::fabs(x - c.xc) < c.half) cross = &c;
  const int side = y < 0 ? 0 : 1;
  const double u = std::fabs(y);
  bool mark = false;
  if (u < L.half[side]) {
    sem = kLidarRoad;
    if (!cross) {
      const double edge = L.lanes * L.lane_w;
      mark = u < 0.12 || std::fabs(u - edge) < 0.08;  // centre and bike-lane lines
      for (int k = 1; k < L.lanes; ++k)               // dashed lane dividers, 3 m in 9 m
        mark |= std::fabs(u - k * L.lane_w) < 0.07 && std::fmod(x + 1e4, 9.0) < 3.0;
    }
  } else if (cross) {
    sem = kLidarRoad;
    const double zebra = u - L.half[side];
    if (zebra > 0.3 && zebra < L.sidewalk[side] - 0.3)
      mark = std::fmod(x - cross->xc + 100.25, 1.0) < 0.5;
    else if (zebra > L.sidewalk[side] + 1.0)
      mark = std::fabs(x - cross->xc) < 0.07 && std::fmod(u, 6.0) < 3.0;
  } else {
    sem = kLidarTerrain;
    rem = 0.35f;
    return;
  }
  rem = mark ? 0.6f : 0.14f;
}

void primitives_at(const Scene& sc, double t, const Pose2& ego, std::vector<Prim>& out) {
  out.clear();
  const Frame f{ego.x, ego.y, std::cos(ego.yaw), std::sin(ego.yaw)};
  const double reach = kLidarMaxRange + 1.0;
  const double lo = ego.x - reach - sc.stat_max_r, hi = ego.x + reach + sc.stat_max_r;
  auto first = std::lower_bound(sc.stat.begin(), sc.stat.end(), lo,
                                [](const Prim& p, double x) { return p.cx < x; });
  for (auto it = first; it != sc.stat.end() && it->cx <= hi; ++it) {
    if (std::hypot(it->cx - ego.x, it->cy - ego.y) - it->bound_r > reach) continue;
    Prim p = *it;
    to_sensor(f, p, it->cx, it->cy);
    out.push_back(p);
  }
  for (const Agent& a : sc.agents) {
    const Path& path = sc.paths[a.path];
    const double s = a.s0 + a.v * t;
    if (s < 0 || s > path.length()) continue;  // not on its way yet, or gone
    const Pose2 p = path.at(s);
    if (std::hypot(p.x - ego.x, p.y - ego.y) > reach + 8) continue;
    const size_t n0 = out.size();
    thing_parts(sc, a, p, s, out);
    for (size_t i = n0; i < out.size(); ++i) to_sensor(f, out[i], out[i].cx, out[i].cy);
  }
}

void cast_scan(const CastInput& in, LidarScan& out) {
  const std::vector<Prim>& prims = *in.prims;
  // Sector lists, each sorted near to far, so a ray stops at the first primitive farther than its
  // current hit.
  std::vector<std::vector<Entry>> sectors(kSectors);
  const double sw = 2 * kPi / kSectors;
  for (int i = 0; i < static_cast<int>(prims.size()); ++i) {
    const Prim& p = prims[i];
    const double d = std::hypot(p.cx, p.cy);
    const float near = static_cast<float>(std::max(0.0, d - p.bound_r));
    if (d <= p.bound_r + 0.05) {
      for (auto& s : sectors) s.push_back({near, i});
      continue;
    }
    const double half = std::asin(std::min(1.0, p.bound_r / d)), mid = std::atan2(p.cy, p.cx);
    const int s0 = static_cast<int>(std::floor((mid - half) / sw));
    const int s1 = static_cast<int>(std::floor((mid + half) / sw));
    for (int s = s0; s <= s1; ++s)
      sectors[((s % kSectors) + kSectors) % kSectors].push_back({near, i});
  }
  for (auto& s : sectors)
    std::sort(s.begin(), s.end(), [](const Entry& a, const Entry& b) {
      return a.near < b.near || (a.near == b.near && a.index < b.index);
    });

  const std::vector<Ray>& rays = ray_table();
  const float o[3] = {0.0f, 0.0f, static_cast<float>(kLidarHeight)};
  const float max_range = static_cast<float>(kLidarMaxRange);
  const double ce_yaw = std::cos(in.ego.yaw), se_yaw = std::sin(in.ego.yaw);
  std::vector<std::vector<float>> pts(kLidarBeams);
  std::vector<std::vector<uint32_t>> lab(kLidarBeams);

  // Each beam is filled independently and concatenated in beam order: the output does not depend
  // on the thread count or the schedule.
#pragma omp parallel for schedule(dynamic, 1)
  for (int b = 0; b < kLidarBeams; ++b) {
    std::vector<float>& P = pts[b];
    std::vector<uint32_t>& Lb = lab[b];
    P.reserve(4 * kLidarColumns);
    Lb.reserve(kLidarColumns);
    for (int col = 0; col < kLidarColumns; ++col) {
      const Ray& r = rays[static_cast<size_t>(b) * kLidarColumns + col];
      const float d[3] = {r.ce * r.ca, r.ce * r.sa, r.se};
      float best = max_range, n[3] = {0, 0, 1};
      uint16_t sem = 0, inst = 0;
      float base = 0;
      bool ground = false;
      if (r.se < 0) {
        const float tg = o[2] / -r.se;
        if (tg < best) best = tg, ground = true;
      }
      const std::vector<Entry>& list = sectors[r.sector];
      for (const Entry& e : list) {
        if (e.near > best * r.ce) break;  // farther than the current hit, in the ground plane
        float t, nn[3];
        const Prim& p = prims[e.index];
        if (intersect(p, o, d, best, t, nn)) {
          best = t, ground = false;
          n[0] = nn[0], n[1] = nn[1], n[2] = nn[2];
          sem = p.sem, inst = p.inst, base = p.remission;
        }
      }
      if (best >= max_range) continue;  // nothing within range: no return
      if (ground) {
        const double hx = best * d[0], hy = best * d[1];
        classify_ground(in.scene->layout, in.ego.x + ce_yaw * hx - se_yaw * hy,
                        in.ego.y + se_yaw * hx + ce_yaw * hy, sem, base);
        n[0] = n[1] = 0, n[2] = 1;
      }
      // Per-ray noise from a hash of (seed, sequence, scan, ray): no shared random stream.
      const uint64_t key = mix64(in.scan_key ^ (static_cast<uint64_t>(b) * kLidarColumns + col));
      const double u_drop = unit(key);
      const double g1 = gauss(mix64(key + 1)), g2 = gauss(mix64(key + 2));
      const double cos_inc = std::fabs(n[0] * d[0] + n[1] * d[1] + n[2] * d[2]);
      const double rem = std::clamp(
          base * (0.55 + 0.45 * cos_inc) * (1.0 - 0.2 * best / max_range) + kRemSigma * g2, 0.0,
          1.0);
      // Return probability: lower at grazing incidence and for dark, distant surfaces.
      double keep = (1.0 - kDropout) * (0.5 + 0.5 * std::min(1.0, cos_inc / 0.1));
      if (rem < 0.08) keep *= 1.0 - 0.5 * (best / max_range);
      if (u_drop >= keep) continue;
      const float range = best + static_cast<float>(kRangeSigma * g1);
      P.push_back(range * d[0]);
      P.push_back(range * d[1]);
      P.push_back(range * d[2]);
      P.push_back(static_cast<float>(rem));
      Lb.push_back(static_cast<uint32_t>(sem) | (static_cast<uint32_t>(inst) << 16));
    }
  }
  size_t total = 0;
  for (const auto& l : lab) total += l.size();
  out.points.resize(4 * total);
  out.labels.resize(total);
  size_t at = 0;
  for (int b = 0; b < kLidarBeams; ++b) {
    std::memcpy(out.points.data() + 4 * at, pts[b].data(), pts[b].size() * sizeof(float));
    std::memcpy(out.labels.data() + at, lab[b].data(), lab[b].size() * sizeof(uint32_t));
    at += lab[b].size();
  }
}

}  // namespace mopt::synth::lidar
