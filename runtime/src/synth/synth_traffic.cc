// The camera generator: vehicles, their lanes and speeds, and the planned full occlusion.

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "mopt/error.h"
#include "synth/synth_internal.h"

namespace mopt::synth {

Vehicle SynthSequence::Impl::make_vehicle(Rng& r, int class_id) const {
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
    cv::Scalar cargo = r.chance(0.6) ? jitter(r, rgb(225, 225, 220), 0.08) : jitter(r, body, 0.15);
    v.parts.push_back(rect(0.1, 0.35, L - 0.2, 0.75, rgb(40, 40, 42), true));  // chassis rail
    v.parts.push_back(rect(0, box_bottom, lb, hb, cargo, true));
    v.parts.push_back(rect(0.02, hb - 0.15, lb - 0.02, hb - 0.05, scale_color(cargo, 0.8), false));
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

int SynthSequence::Impl::random_class(Rng& r) const {
  double u = r.uniform();
  return u < 0.58 ? kCar : u < 0.83 ? kVan : kTruck;
}

bool SynthSequence::Impl::plan_event(Rng& r, int K, int ts, Vehicle& occluder,
                                     Vehicle& occludee) const {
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

void SynthSequence::Impl::fill_lane(Rng& r, int lane, double speed_signed, const Vehicle* anchor,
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

void SynthSequence::Impl::plan_traffic(Rng& r) {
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

bool SynthSequence::Impl::verify_event() const {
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

}  // namespace mopt::synth
