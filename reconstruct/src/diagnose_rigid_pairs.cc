// Tag landmark names and the rigid distances they imply (see diagnose_context.h).
#include <map>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {

TagName ParseTagName(const std::string& name) {
  TagName t;
  const auto last = name.rfind('_');
  if (last == std::string::npos || last == 0 || last + 2 != name.size()) return t;
  const char k = name[last + 1];
  if (k == 'c') {
    t.corner = -1;
  } else if (k >= '0' && k <= '3') {
    t.corner = k - '0';
  } else {
    return t;
  }
  const std::string tag = name.substr(0, last);
  const auto prev = tag.rfind('_');
  if (prev == std::string::npos || prev == 0 || prev + 1 == tag.size()) return t;
  for (std::size_t i = prev + 1; i < tag.size(); ++i) {
    if (tag[i] < '0' || tag[i] > '9') return t;
  }
  t.ok = true;
  t.segment = tag.substr(0, prev);
  t.tag = tag;
  return t;
}

std::vector<RigidPair> RigidPairs(const std::vector<std::string>& names, double tag_size_m) {
  std::vector<RigidPair> pairs;
  std::map<std::string, std::array<int, 5>> tags;  // tag → landmark of centre, corners 0..3
  std::map<std::string, std::vector<std::string>> segment_tags;
  for (int l = 0; l < static_cast<int>(names.size()); ++l) {
    const TagName t = ParseTagName(names[l]);
    if (!t.ok) continue;
    auto it = tags.find(t.tag);
    if (it == tags.end()) {
      it = tags.emplace(t.tag, std::array<int, 5>{-1, -1, -1, -1, -1}).first;
      segment_tags[t.segment].push_back(t.tag);
    }
    it->second[t.corner + 1] = l;
  }
  if (tag_size_m > 0.0) {
    for (const auto& [tag, idx] : tags) {
      const int* k = &idx[1];
      for (int s = 0; s < 4; ++s) {
        if (k[s] >= 0 && k[(s + 1) % 4] >= 0) pairs.push_back({k[s], k[(s + 1) % 4], tag_size_m});
      }
      for (int s = 0; s < 2; ++s) {
        if (k[s] >= 0 && k[s + 2] >= 0)
          pairs.push_back({k[s], k[s + 2], std::numbers::sqrt2 * tag_size_m});
      }
    }
  }
  for (const auto& [segment, list] : segment_tags) {
    for (std::size_t i = 0; i < list.size(); ++i) {
      for (std::size_t j = i + 1; j < list.size(); ++j) {
        const auto& a = tags[list[i]];
        const auto& b = tags[list[j]];
        const int la = a[0] >= 0 ? a[0] : a[1];
        const int lb = b[0] >= 0 ? b[0] : b[1];
        if (la >= 0 && lb >= 0) pairs.push_back({la, lb, kNaN});
      }
    }
  }
  return pairs;
}

}  // namespace kt::reconstruct::internal
