// The one table of libapriltag's tag families (and Kalibr's wide-border tag36h11) (name,
// constructor, destructor, whether the template fit models it) and libapriltag's pixel origin
// (internal to vision/; the public view is kinetrace/vision/apriltag_family.h).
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

// Kalibr's AprilGrid tags ("tag36h11b2"): tag36h11's code words behind a black border two cells
// wide — a 10-cell black square, 12 cells with the white ring — as Kalibr's target generator
// prints them (its tag detector is set to a black border of 2). libapriltag decodes any layout
// its family struct describes, so this is tag36h11 with every bit one cell further in.
inline apriltag_family_t* Tag36h11Border2Create() {
  apriltag_family_t* f = tag36h11_create();
  if (f == nullptr) return nullptr;
  for (uint32_t i = 0; i < f->nbits; ++i) {
    f->bit_x[i] += 1;
    f->bit_y[i] += 1;
  }
  f->width_at_border += 2;
  f->total_width += 2;
  return f;
}

struct AprilTagFamilyFns {
  const char* name;
  apriltag_family_t* (*create)();
  void (*destroy)(apriltag_family_t*);
  bool template_fit;  // TagTemplateRefiner models it (a normal, black-outside border)
};

// tag36h11 first (AprilTagFamilyNames() lists them in this order).
inline constexpr AprilTagFamilyFns kAprilTagFamilies[] = {
    {"tag36h11", tag36h11_create, tag36h11_destroy, true},
    {"tag36h10", tag36h10_create, tag36h10_destroy, true},
    {"tag36h11b2", Tag36h11Border2Create, tag36h11_destroy, true},
    {"tag25h9", tag25h9_create, tag25h9_destroy, true},
    {"tag16h5", tag16h5_create, tag16h5_destroy, true},
    {"tagCircle21h7", tagCircle21h7_create, tagCircle21h7_destroy, false},
    {"tagCircle49h12", tagCircle49h12_create, tagCircle49h12_destroy, false},
    {"tagCustom48h12", tagCustom48h12_create, tagCustom48h12_destroy, false},
    {"tagStandard41h12", tagStandard41h12_create, tagStandard41h12_destroy, false},
    {"tagStandard52h13", tagStandard52h13_create, tagStandard52h13_destroy, false},
};

// The family called `name`, or nullptr.
inline const AprilTagFamilyFns* FindFamilyFns(std::string_view name) {
  for (const AprilTagFamilyFns& f : kAprilTagFamilies) {
    if (name == f.name) return &f;
  }
  return nullptr;
}

// libapriltag's origin is the top-left corner of the first pixel (measured; docs/decisions.md):
// its coordinates minus this are OpenCV's.
inline constexpr double kAprilTagOriginOffsetPx = 0.5;

}  // namespace kt::vision::internal
