// libapriltag's tag families by name, and its pixel origin (internal to vision/).
#pragma once

#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag25h9.h>
#include <apriltag/tag36h10.h>
#include <apriltag/tag36h11.h>
#include <apriltag/tagCircle21h7.h>
#include <apriltag/tagCircle49h12.h>
#include <apriltag/tagCustom48h12.h>
#include <apriltag/tagStandard41h12.h>
#include <apriltag/tagStandard52h13.h>

#include <string_view>

namespace kt::vision::internal {

struct AprilTagFamilyFns {
  const char* name;
  apriltag_family_t* (*create)();
  void (*destroy)(apriltag_family_t*);
};

inline constexpr AprilTagFamilyFns kAprilTagFamilies[] = {
    {"tag36h11", tag36h11_create, tag36h11_destroy},
    {"tag25h9", tag25h9_create, tag25h9_destroy},
    {"tag16h5", tag16h5_create, tag16h5_destroy},
    {"tag36h10", tag36h10_create, tag36h10_destroy},
    {"tagStandard41h12", tagStandard41h12_create, tagStandard41h12_destroy},
    {"tagStandard52h13", tagStandard52h13_create, tagStandard52h13_destroy},
    {"tagCircle21h7", tagCircle21h7_create, tagCircle21h7_destroy},
    {"tagCircle49h12", tagCircle49h12_create, tagCircle49h12_destroy},
    {"tagCustom48h12", tagCustom48h12_create, tagCustom48h12_destroy},
};

// The family called `name`, or nullptr.
inline const AprilTagFamilyFns* FindAprilTagFamily(std::string_view name) {
  for (const AprilTagFamilyFns& f : kAprilTagFamilies) {
    if (name == f.name) return &f;
  }
  return nullptr;
}

// libapriltag's origin is the top-left corner of the first pixel (measured, see
// apriltag_detector.h): its coordinates minus this are OpenCV's.
inline constexpr double kAprilTagOriginOffsetPx = 0.5;

}  // namespace kt::vision::internal
