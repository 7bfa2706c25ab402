// The family table: names, code books and layouts as libapriltag has them, the template-fit flag
// as TagTemplateRefiner accepts it, lookups and errors.
#include "kinetrace/vision/apriltag_family.h"

#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag36h11.h>
#include <apriltag/tagStandard41h12.h>
#include <gtest/gtest.h>

#include <set>
#include <string>

#include "kinetrace/core/error.h"
#include "kinetrace/vision/apriltag_detector.h"
#include "kinetrace/vision/tag_template_refine.h"

namespace kt::vision {
namespace {

TEST(AprilTagFamily, NamesAndCodeCounts) {
  const std::vector<std::string>& names = AprilTagFamilyNames();
  ASSERT_EQ(names.size(), 10u);
  EXPECT_EQ(names.front(), "tag36h11");
  EXPECT_EQ(std::set<std::string>(names.begin(), names.end()).size(), names.size());
  EXPECT_EQ(AprilTagFamilyCodes("tag36h11"), 587);
  EXPECT_EQ(AprilTagFamilyCodes("tag25h9"), 35);
  EXPECT_EQ(AprilTagFamilyCodes("tag16h5"), 30);
  EXPECT_EQ(AprilTagFamilyCodes("tagStandard41h12"), 2115);
  EXPECT_EQ(AprilTagFamilyCodes("tag99h99"), 0);
  EXPECT_EQ(FindAprilTagFamily("tag99h99"), nullptr);
  EXPECT_THROW(GetAprilTagFamily("tag99h99"), Error);
  // Every family opens a detector; the template fit accepts exactly the flagged ones. Without bit
  // correction: the correction table of the large families takes tens of seconds to build.
  AprilTagOptions exact;
  exact.max_bits_corrected = 0;
  for (const std::string& name : names) {
    const AprilTagFamily& f = GetAprilTagFamily(name);
    EXPECT_EQ(f.name, name);
    EXPECT_EQ(&f, FindAprilTagFamily(name));  // built once
    EXPECT_EQ(static_cast<int>(f.code_words.size()), f.codes);
    EXPECT_EQ(TagTemplateRefiner::Supports(name), f.template_fit) << name;
    EXPECT_EQ(f.template_fit, !f.reversed_border) << name;
    const AprilTagDetector det(name, exact);
    EXPECT_EQ(det.cells_across(), f.width_at_border) << name;
    EXPECT_EQ(det.reversed_border(), f.reversed_border) << name;
  }
}

TEST(AprilTagFamily, LayoutIsLibapriltags) {
  struct Ref {
    const char* name;
    apriltag_family_t* (*create)();
    void (*destroy)(apriltag_family_t*);
  };
  for (const Ref& r :
       {Ref{"tag36h11", tag36h11_create, tag36h11_destroy},
        Ref{"tag16h5", tag16h5_create, tag16h5_destroy},
        Ref{"tagStandard41h12", tagStandard41h12_create, tagStandard41h12_destroy}}) {
    apriltag_family_t* lib = r.create();
    const AprilTagFamily& f = GetAprilTagFamily(r.name);
    EXPECT_EQ(f.codes, static_cast<int>(lib->ncodes));
    EXPECT_EQ(f.total_width, lib->total_width);
    EXPECT_EQ(f.width_at_border, lib->width_at_border);
    EXPECT_EQ(f.reversed_border, lib->reversed_border);
    ASSERT_EQ(f.bits(), static_cast<int>(lib->nbits));
    for (int i = 0; i < f.bits(); ++i) {
      EXPECT_EQ(f.bit_cells[i][0], static_cast<std::int32_t>(lib->bit_x[i]));
      EXPECT_EQ(f.bit_cells[i][1], static_cast<std::int32_t>(lib->bit_y[i]));
    }
    for (int id = 0; id < f.codes; ++id) {
      ASSERT_EQ(f.code_words[id], lib->codes[id]) << r.name << " id " << id;
      EXPECT_EQ(f.Bit(id, 0), ((lib->codes[id] >> (lib->nbits - 1)) & 1u) != 0);
    }
    r.destroy(lib);
  }
}

// Kalibr's wide-border tag36h11: the same code words, every bit one cell further in, a 10-cell
// quad in a 12-cell pattern.
TEST(AprilTagFamily, KalibrWideBorderTag36h11) {
  const AprilTagFamily& narrow = GetAprilTagFamily("tag36h11");
  const AprilTagFamily& wide = GetAprilTagFamily("tag36h11b2");
  EXPECT_EQ(wide.code_words, narrow.code_words);
  EXPECT_EQ(wide.width_at_border, 10);
  EXPECT_EQ(wide.total_width, 12);
  EXPECT_FALSE(wide.reversed_border);
  ASSERT_EQ(wide.bits(), 36);
  for (int i = 0; i < 36; ++i) {
    EXPECT_EQ(wide.bit_cells[i][0], narrow.bit_cells[i][0] + 1);
    EXPECT_EQ(wide.bit_cells[i][1], narrow.bit_cells[i][1] + 1);
    EXPECT_GE(wide.bit_cells[i][0], 2);
    EXPECT_LE(wide.bit_cells[i][0], 7);
  }
}

}  // namespace
}  // namespace kt::vision
