#include "eval/pairing.h"

#include <map>
#include <set>

#include "mopt/error.h"

namespace mopt::eval {

namespace {

std::string frame_name(const FrameRef& r) {
  return (r.sequence.empty() ? std::string("") : "'" + r.sequence + "' ") + "frame " +
         std::to_string(r.frame) + " (" + r.path + ")";
}

}  // namespace

Pairing pair_frames(const std::vector<FrameRef>& gt, const std::vector<FrameRef>& pred,
                    bool missing_empty) {
  Pairing out;
  std::set<std::string> gseqs, pseqs;
  for (const auto& r : gt) gseqs.insert(r.sequence);
  for (const auto& r : pred) pseqs.insert(r.sequence);
  // One GT sequence against one predicted sequence: pair them even if the folder names differ.
  const bool single = gseqs.size() == 1 && pseqs.size() == 1 && *gseqs.begin() != *pseqs.begin();
  if (single)
    out.notes.push_back("pairing the only GT sequence '" + *gseqs.begin() +
                        "' with the only predicted sequence '" + *pseqs.begin() + "'");
  std::map<std::pair<std::string, int64_t>, const FrameRef*> index;
  for (const auto& r : pred) index[{single ? std::string() : r.sequence, r.frame}] = &r;
  std::vector<std::string> missing;
  size_t used = 0;
  for (const auto& g : gt) {
    auto it = index.find({single ? std::string() : g.sequence, g.frame});
    if (it == index.end()) {
      missing.push_back(frame_name(g));
      out.pairs.push_back({&g, nullptr});
    } else {
      out.pairs.push_back({&g, it->second});
      ++used;
    }
  }
  out.missing = static_cast<int64_t>(missing.size());
  out.unpaired_predictions = static_cast<int64_t>(pred.size() - used);
  if (!missing.empty() && !missing_empty) {
    std::string msg = "no prediction for " + std::to_string(missing.size()) + " GT frame(s): ";
    for (size_t i = 0; i < missing.size() && i < 10; ++i) msg += (i ? "; " : "") + missing[i];
    if (missing.size() > 10) msg += "; ...";
    msg += " (use --missing empty to count them as empty predictions)";
    throw Error(msg);
  }
  return out;
}

}  // namespace mopt::eval
