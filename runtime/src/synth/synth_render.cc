// The camera generator: drawing a frame into the rgb, class and instance maps, then shading it.

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "mopt/error.h"
#include "synth/synth_internal.h"

namespace mopt::synth {

void SynthSequence::Impl::draw_prim(Canvas& c, const View& v, const Prim& p) const {
  if (p.is_ellipse) {
    double zc = p.center.z - v.e;
    if (zc <= kMinDepth) return;
    c.ellipse(project(v, p.center), p.rx * f / zc, p.ry * f / zc, p.color, p.class_id, 0, p.label);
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

void SynthSequence::Impl::draw_vehicle(Canvas& c, const Vehicle& veh, const Placement& p,
                                       bool labels_only) const {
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

SynthFrame SynthSequence::Impl::render(int t, bool labels_only) const {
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

void SynthSequence::Impl::shade(Canvas& c, int t, const View& v) const {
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

}  // namespace mopt::synth
