// The family table (apriltag_families.h) and the code books read from libapriltag.
#include "kinetrace/vision/apriltag_family.h"

#include <memory>
#include <mutex>

#include "apriltag_families.h"
#include "kinetrace/core/error.h"

namespace kt::vision {
namespace {

constexpr std::size_t kFamilies = std::size(internal::kAprilTagFamilies);

AprilTagFamily Read(const internal::AprilTagFamilyFns& fns) {
  apriltag_family_t* f = fns.create();
  if (f == nullptr) throw Error::Internal("libapriltag could not create the family");
  AprilTagFamily out;
  out.name = fns.name;
  out.codes = static_cast<int>(f->ncodes);
  out.total_width = f->total_width;
  out.width_at_border = f->width_at_border;
  out.reversed_border = f->reversed_border;
  out.template_fit = fns.template_fit;
  out.bit_cells.resize(f->nbits);
  // bit_x and bit_y are signed offsets stored as uint32_t by libapriltag.
  for (std::uint32_t i = 0; i < f->nbits; ++i) {
    out.bit_cells[i] = {static_cast<std::int32_t>(f->bit_x[i]),
                        static_cast<std::int32_t>(f->bit_y[i])};
  }
  out.code_words.assign(f->codes, f->codes + f->ncodes);
  fns.destroy(f);
  return out;
}

}  // namespace

const std::vector<std::string>& AprilTagFamilyNames() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> v;
    for (const internal::AprilTagFamilyFns& f : internal::kAprilTagFamilies) v.emplace_back(f.name);
    return v;
  }();
  return names;
}

const AprilTagFamily* FindAprilTagFamily(std::string_view name) {
  static std::once_flag once[kFamilies];
  static std::unique_ptr<const AprilTagFamily> table[kFamilies];
  for (std::size_t k = 0; k < kFamilies; ++k) {
    if (name != internal::kAprilTagFamilies[k].name) continue;
    std::call_once(once[k], [k] {
      table[k] = std::make_unique<const AprilTagFamily>(Read(internal::kAprilTagFamilies[k]));
    });
    return table[k].get();
  }
  return nullptr;
}

const AprilTagFamily& GetAprilTagFamily(std::string_view name) {
  if (const AprilTagFamily* f = FindAprilTagFamily(name)) return *f;
  std::string known;
  for (const std::string& n : AprilTagFamilyNames()) known += (known.empty() ? "" : ", ") + n;
  throw Error::BadInput(
      "", "unknown AprilTag family '" + std::string(name) + "' (known: " + known + ")");
}

int AprilTagFamilyCodes(std::string_view name) {
  const AprilTagFamily* f = FindAprilTagFamily(name);
  return f != nullptr ? f->codes : 0;
}

}  // namespace kt::vision
