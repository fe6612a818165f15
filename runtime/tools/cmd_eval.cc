// `mopt eval`: compares predicted panoptic-tracking labels with ground truth (docs/eval.md).
#include <malloc.h>
#include <omp.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <set>
#include <sstream>

#include "command.h"
#include "datasets/readers.h"
#include "eval/metrics.h"
#include "eval/pairing.h"
#include "eval/partial.h"
#include "eval/report.h"
#include "mopt/error.h"
#include "util/atomic_file.h"

namespace fs = std::filesystem;
using namespace mopt::eval;
using namespace mopt::datasets;

namespace {

struct EvalArgs {
  std::string gt, pred, gt_format, pred_format, classes, label_map, json, partial, sequences;
  std::vector<std::string> merge;
  std::string missing = "error", ids = "last-matched", mots_rules = "mopt";
  int camera = 0, threads = 0, vpq_stride = 5, lstq_min_points = 30, min_points = -1;
  double iou = 0.5;
  bool iou_inclusive = false, absent_as_zero = false, no_vpq = false, no_per_class = false;
  bool quiet = false;
};

std::string default_classes(Format f) {
  switch (f) {
    case Format::kKittiMotsPng:
    case Format::kKittiMotsTxt:
      return "kitti-mots";
    case Format::kSemanticKitti:
      return "semantickitti";
    case Format::kKittiStep:
      return "kitti-step";
    default:
      return "vkitti2";
  }
}

// Reads one side of a frame pair.
class Side {
 public:
  Side(Format f, std::string root, const ClassSet& classes, const LabelMap* label_map,
       bool ground_truth, int min_points)
      : f_(f),
        root_(std::move(root)),
        classes_(classes),
        label_map_(label_map),
        ground_truth_(ground_truth),
        min_points_(min_points) {}

  // Loads what a sequence needs once (colors.txt, txt files) before frames are read in parallel.
  void prepare(const FrameRef& r) {
    if (f_ == Format::kVkitti2 && !colors_.count(r.sequence)) {
      const fs::path c = fs::path(root_) / r.sequence / "colors.txt";
      colors_[r.sequence] =
          fs::exists(c) ? load_vkitti2_colors(c.string(), classes_) : colors_from_classes(classes_);
    }
    if (f_ == Format::kKittiMotsTxt && !txt_.count(r.path))
      txt_[r.path] = std::make_unique<KittiMotsTxt>(r.path);
  }

  mopt::PanopticFrame read(const FrameRef& r, int rows, int cols) const {
    switch (f_) {
      case Format::kMopt:
        return read_mopt_png(r.path);
      case Format::kVkitti2:
        return read_vkitti2(r.path, r.path2, colors_.at(r.sequence), classes_);
      case Format::kKittiMotsPng:
        return read_kitti_mots_png(r.path);
      case Format::kKittiMotsTxt:
        return txt_.at(r.path)->frame(r.frame, rows, cols);
      case Format::kSemanticKitti: {
        // GT tracks become (class, instance): SemanticKITTI instance ids repeat across classes.
        mopt::PanopticFrame f =
            read_semantickitti_label(r.path, *label_map_, ground_truth_ ? &classes_ : nullptr);
        if (min_points_ > 0) drop_small_things(f, classes_, min_points_);
        return f;
      }
      case Format::kKittiStep:
        return read_kitti_step_png(r.path, classes_, ground_truth_);
    }
    throw mopt::Error("unreachable");
  }

 private:
  Format f_;
  std::string root_;
  const ClassSet& classes_;
  const LabelMap* label_map_;
  bool ground_truth_;
  int min_points_;
  std::map<std::string, ColorMap> colors_;
  std::map<std::string, std::unique_ptr<KittiMotsTxt>> txt_;
};

// --sequences: keeps the GT frames of the listed sequences (and the predictions of the same
// names); a listed sequence the GT does not have is an error.
void keep_sequences(const std::string& list, const std::string& gt_root, std::vector<FrameRef>& gt,
                    std::vector<FrameRef>& pred) {
  std::set<std::string> want, have;
  std::stringstream ss(list);
  for (std::string s; std::getline(ss, s, ',');)
    if (!s.empty()) want.insert(s);
  for (const auto& r : gt) have.insert(r.sequence);
  for (const auto& s : want)
    if (!have.count(s)) {
      std::string names;
      for (const auto& h : have) names += (names.empty() ? "" : ", ") + h;
      throw mopt::Error("--sequences: '" + s + "' is not a sequence of " + gt_root +
                        " (it has: " + names + ")");
    }
  auto drop = [&](std::vector<FrameRef>& v) {
    v.erase(std::remove_if(v.begin(), v.end(),
                           [&](const FrameRef& r) { return !want.count(r.sequence); }),
            v.end());
  };
  drop(gt);
  drop(pred);
}

// --merge: the report of several --partial files, as one run over all of their sequences.
int run_merge(const EvalArgs& a) {
  Partial all;
  for (const auto& path : a.merge) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw mopt::Error(path + ": cannot read the partial results file");
    std::stringstream text;
    text << in.rdbuf();
    merge_partial(all, parse_partial(text.str(), path), path);
  }
  const Results r = results(all);
  std::printf("%s", results_table(r, !a.no_per_class).c_str());
  if (!a.partial.empty()) mopt::util::write_file_atomic(a.partial, partial_json(all));
  if (!a.json.empty()) {
    std::string files;
    for (const auto& p : a.merge) files += (files.empty() ? "" : ", ") + p;
    mopt::util::write_file_atomic(
        a.json, results_json(r, {{"merged", files}, {"classes", all.classes.name()}}));
  }
  return 0;
}

int run_eval(const EvalArgs& a) {
  if (!a.merge.empty()) {
    if (!a.gt.empty() || !a.pred.empty())
      throw mopt::Error("--merge takes partial results files, not --gt/--pred");
    return run_merge(a);
  }
  if (a.gt.empty() || a.pred.empty())
    throw mopt::Error("--gt and --pred are required (or --merge with partial results files)");
  // Every frame decodes a few MB of images: keep freed blocks in the heap instead of returning them
  // to the kernel, so each frame does not pay for fresh page faults (about a third of the run time
  // otherwise).
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
  // Without --gt-format: SemanticKITTI when the GT folder holds .label files, else Virtual KITTI 2.
  const Format gf =
      a.gt_format.empty() ? detect_format(a.gt, Format::kVkitti2) : parse_format(a.gt_format);
  if (a.gt_format.empty() && gf == Format::kSemanticKitti && !a.quiet)
    std::fprintf(stderr, "mopt eval: note: .label files in %s: --gt-format semantickitti\n",
                 a.gt.c_str());
  const Format pf = parse_format(a.pred_format.empty()
                                     ? (gf == Format::kSemanticKitti || gf == Format::kKittiMotsTxt
                                            ? format_name(gf)
                                            : std::string("mopt"))
                                     : a.pred_format);
  if (gf == Format::kMopt && a.classes.empty() && !a.quiet)
    std::fprintf(stderr, "mopt eval: note: --classes not given, using vkitti2\n");
  const ClassSet classes = ClassSet::from_spec(a.classes.empty() ? default_classes(gf) : a.classes);
  const LabelMap label_map =
      a.label_map.empty() ? builtin_semantickitti_map() : load_label_map(a.label_map);
  Options opt;
  opt.iou_threshold = a.iou;
  opt.iou_inclusive = a.iou_inclusive;
  opt.absent_as_zero = a.absent_as_zero;
  opt.compute_vpq = !a.no_vpq;
  opt.vpq_stride = a.vpq_stride;
  opt.vpq_k = {0, a.vpq_stride, 2 * a.vpq_stride, 3 * a.vpq_stride};
  opt.lstq_min_points = a.lstq_min_points;
  if (a.ids == "last-matched")
    opt.ids_mode = IdsMode::kLastMatched;
  else if (a.ids == "consecutive")
    opt.ids_mode = IdsMode::kConsecutive;
  else
    throw mopt::Error("--ids must be last-matched or consecutive, not '" + a.ids + "'");
  if (a.mots_rules != "mopt" && a.mots_rules != "kitti")
    throw mopt::Error("--mots-rules must be mopt or kitti, not '" + a.mots_rules + "'");
  opt.mots_rules = a.mots_rules == "kitti" ? MotsRules::kKitti : MotsRules::kMopt;
  if (a.missing != "error" && a.missing != "empty")
    throw mopt::Error("--missing must be error or empty, not '" + a.missing + "'");
  if (a.threads > 0) omp_set_num_threads(a.threads);

  std::vector<FrameRef> gt = list_frames(gf, a.gt, a.camera);
  if (gt.empty()) throw mopt::Error(a.gt + ": no ground-truth frames found");
  std::vector<FrameRef> pred = list_frames(pf, a.pred, a.camera);
  if (!a.sequences.empty()) keep_sequences(a.sequences, a.gt, gt, pred);
  if (pf == Format::kKittiMotsTxt) {
    // A sequence's txt file lists only frames with objects: the other frames are empty, not
    // missing.
    std::map<std::string, std::string> files;
    for (const auto& r : pred) files[r.sequence] = r.path;
    std::set<std::pair<std::string, int64_t>> have;
    for (const auto& r : pred) have.insert({r.sequence, r.frame});
    const bool single = files.size() == 1;
    for (const auto& g : gt) {
      auto it = single ? files.begin() : files.find(g.sequence);
      if (it == files.end()) continue;
      if (!have.count({it->first, g.frame})) pred.push_back({it->first, g.frame, it->second, ""});
    }
  }
  const Pairing pairing = pair_frames(gt, pred, a.missing == "empty");
  if (!a.quiet) {
    for (const auto& n : pairing.notes) std::fprintf(stderr, "mopt eval: note: %s\n", n.c_str());
    if (pairing.missing)
      std::fprintf(stderr, "mopt eval: %lld GT frame(s) without a prediction counted as empty\n",
                   static_cast<long long>(pairing.missing));
    if (pairing.unpaired_predictions)
      std::fprintf(stderr, "mopt eval: %lld prediction(s) without GT ignored\n",
                   static_cast<long long>(pairing.unpaired_predictions));
  }

  // MOPT's SemanticKITTI evaluation leaves out thing segments of fewer than 50 points.
  const int min_points = a.min_points >= 0 ? a.min_points : (gf == Format::kSemanticKitti ? 50 : 0);
  if (min_points > 0 && gf != Format::kSemanticKitti)
    throw mopt::Error("--min-points applies to SemanticKITTI point clouds only");
  Side gside(gf, a.gt, classes, &label_map, true, min_points),
      pside(pf, a.pred, classes, &label_map, false, min_points);
  Evaluator ev(classes, opt);
  const size_t n = pairing.pairs.size();
  const size_t batch = 32;
  for (size_t begin = 0; begin < n;) {
    // A batch stays inside one sequence, so that per-sequence files are loaded once, in order.
    size_t end = begin;
    while (end < n && end - begin < batch &&
           pairing.pairs[end].gt->sequence == pairing.pairs[begin].gt->sequence)
      ++end;
    for (size_t i = begin; i < end; ++i) {
      gside.prepare(*pairing.pairs[i].gt);
      if (pairing.pairs[i].pred) pside.prepare(*pairing.pairs[i].pred);
    }
    std::vector<std::vector<PairCount>> counted(end - begin);
    std::vector<std::string> errors(end - begin);
#pragma omp parallel for schedule(dynamic, 1)
    for (long i = static_cast<long>(begin); i < static_cast<long>(end); ++i) {
      const FramePair& fp = pairing.pairs[i];
      try {
        const mopt::PanopticFrame g = gside.read(*fp.gt, 0, 0);
        const mopt::PanopticFrame p = fp.pred
                                          ? pside.read(*fp.pred, g.class_map.rows, g.class_map.cols)
                                          : void_frame(g.class_map.rows, g.class_map.cols);
        // Point clouds: say "points" and name both files, rather than an image size. Counted from
        // the file sizes, since an empty scan is read as one void point.
        if (fp.pred && gf == Format::kSemanticKitti && pf == Format::kSemanticKitti) {
          const auto gn = fs::file_size(fp.gt->path) / 4, pn = fs::file_size(fp.pred->path) / 4;
          if (gn != pn)
            throw mopt::Error(fp.pred->path + ": " + std::to_string(pn) +
                              " points, but the ground truth " + fp.gt->path + " has " +
                              std::to_string(gn) + " (sequence '" + fp.gt->sequence + "' frame " +
                              std::to_string(fp.gt->frame) + ")");
        }
        const std::string where = "sequence '" + fp.gt->sequence + "' frame " +
                                  std::to_string(fp.gt->frame) + " (gt " + fp.gt->path +
                                  (fp.pred ? ", prediction " + fp.pred->path : "") + ")";
        counted[i - begin] = count_pairs(g, p, classes, where);
      } catch (const std::exception& e) {
        errors[i - begin] = e.what();
      }
    }
    for (size_t i = begin; i < end; ++i) {
      if (!errors[i - begin].empty()) throw mopt::Error(errors[i - begin]);
      ev.add_pairs(pairing.pairs[i].gt->sequence, pairing.pairs[i].gt->frame,
                   std::move(counted[i - begin]));
    }
    begin = end;
  }
  const Partial part = ev.partial();
  if (!a.partial.empty()) mopt::util::write_file_atomic(a.partial, partial_json(part));
  const Results r = results(part);
  std::printf("%s", results_table(r, !a.no_per_class).c_str());
  if (!a.json.empty()) {
    std::map<std::string, std::string> info = {
        {"gt", a.gt},
        {"pred", a.pred},
        {"gt_format", format_name(gf)},
        {"pred_format", format_name(pf)},
        {"classes", classes.name()},
        {"missing", a.missing},
        {"missing_predictions", std::to_string(pairing.missing)},
        {"unpaired_predictions", std::to_string(pairing.unpaired_predictions)}};
    for (size_t i = 0; i < pairing.notes.size(); ++i)
      info["note" + std::to_string(i)] = pairing.notes[i];
    mopt::util::write_file_atomic(a.json, results_json(r, info));
  }
  return 0;
}

std::function<int()> setup_eval(CLI::App& app) {
  auto a = std::make_shared<EvalArgs>();
  auto* cmd = app.add_subcommand(
      "eval",
      "Evaluate panoptic-tracking predictions against ground truth: sPTQ, PTQ, PQ/SQ/RQ, IDS, "
      "MOTSA/sMOTSA/MOTSP, mIoU, STQ, LSTQ, HOTA, IDF1 and VPQ (formulas and conventions: "
      "docs/eval.md). "
      "Frames are "
      "paired by (sequence, frame number), never by position.");
  cmd->add_option("--gt", a->gt, "ground-truth folder");
  cmd->add_option("--pred", a->pred, "prediction folder");
  cmd->add_option("--gt-format", a->gt_format,
                  "vkitti2 (<scene>/<variation>/frames/classSegmentation/Camera_N/"
                  "classgt_*.png + instanceSegmentation, colors.txt), mopt, kitti-mots-png, "
                  "kitti-mots-txt, semantickitti, kitti-step (panoptic_maps/<split>/<seq>/*.png: "
                  "R semantic, G*256+B instance; the dataset root or a split) (default: "
                  "semantickitti if the GT folder holds .label files, else vkitti2)");
  cmd->add_option("--pred-format", a->pred_format,
                  "mopt (16-bit PNG, class*1000+track, 65535 void; the default), kitti-mots-png, "
                  "kitti-mots-txt, semantickitti, kitti-step (default for semantickitti/"
                  "kitti-mots-txt GT)");
  cmd->add_option("--classes", a->classes,
                  "class set: vkitti2, kitti-mots, semantickitti, cityscapes (19 classes, 8 "
                  "things), kitti-step (the same, person and car tracked) or a JSON file "
                  "(default: from --gt-format)");
  cmd->add_option("--label-map", a->label_map,
                  "SemanticKITTI raw-label -> class JSON map (default: the MOPT ordering)");
  cmd->add_option("--camera", a->camera, "Virtual KITTI 2 camera (default 0)");
  cmd->add_option("--missing", a->missing,
                  "a GT frame without a prediction: 'error' (default) or 'empty' (count it as an "
                  "all-void prediction)");
  cmd->add_flag("--absent-as-zero", a->absent_as_zero,
                "average classes absent from GT and predictions as 0, like the official MOPT "
                "script (default: leave them out of the means)");
  cmd->add_option("--iou-threshold", a->iou, "match threshold (default 0.5)");
  cmd->add_flag("--iou-inclusive", a->iou_inclusive,
                "match when IoU >= threshold (TrackEval) instead of the paper's IoU > threshold");
  cmd->add_option("--ids", a->ids,
                  "ID switches: 'last-matched' (paper and official script: compare with the last "
                  "matched predicted id, across gaps; default) or 'consecutive' (nuScenes: only "
                  "when the GT track was matched in the previous frame too)");
  cmd->add_option("--mots-rules", a->mots_rules,
                  "rules of the MOTS rows and HOTA/IDF1: 'mopt' (GT void out of the IoU union, as "
                  "for PQ; default) or 'kitti' (the KITTI-MOTS benchmark as TrackEval computes it: "
                  "plain mask IoU, unmatched predictions mostly on void removed, CLEAR matching)");
  cmd->add_option("--vpq-stride", a->vpq_stride,
                  "VPQ windows hold frames this many frame numbers apart; k = 0, s, 2s, 3s "
                  "(default 5: k = 0, 5, 10, 15 as in Cityscapes-VPS)");
  cmd->add_option("--lstq-min-points", a->lstq_min_points,
                  "LSTQ: a GT instance counts in a scan only with more than this many points "
                  "there (default 30, 4D-PLS Panoptic4DEval; its evaluate_4dpanoptic.py uses 50)");
  cmd->add_option("--min-points", a->min_points,
                  "point clouds: thing segments (GT and predicted) of fewer points in a scan "
                  "become void before matching (default 50, MOPT's SemanticKITTI evaluation; 0: "
                  "keep all)");
  cmd->add_flag("--no-vpq", a->no_vpq, "skip VPQ (it keeps per-frame pair counts in memory)");
  cmd->add_option("--json", a->json, "write every number (fractions, not percent) to this file");
  cmd->add_option("--sequences", a->sequences,
                  "evaluate only these GT sequences (comma-separated names, as the report's "
                  "partial file lists them): one shard of a dataset");
  cmd->add_option("--partial", a->partial,
                  "also write this shard's per-sequence statistics to this file, for --merge");
  cmd->add_option("--merge", a->merge,
                  "print (and with --json write) the report of these --partial files as one run "
                  "over all their sequences; they must not share a sequence")
      ->expected(1, -1);
  cmd->add_flag("--no-per-class", a->no_per_class, "print only the summary table");
  cmd->add_option("--threads", a->threads, "OpenMP threads (default: all cores)");
  cmd->add_flag("--quiet", a->quiet, "no notes on stderr");
  return [a]() { return run_eval(*a); };
}

}  // namespace

MOPT_REGISTER_COMMAND(setup_eval);
