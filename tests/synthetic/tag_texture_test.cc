// Tests of the tag patterns: layout facts of tag36h11, and agreement with libapriltag's own
// renderer (apriltag_to_image, in apriltag-utils) for every family and many ids.
#include "kinetrace/synthetic/tag_texture.h"

#include "kinetrace/core/error.h"

#include <apriltag/apriltag.h>
#include <apriltag/common/image_u8.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag25h9.h>
#include <apriltag/tag36h10.h>
#include <apriltag/tag36h11.h>
#include <apriltag/tagCircle21h7.h>
#include <apriltag/tagCircle49h12.h>
#include <apriltag/tagCustom48h12.h>
#include <apriltag/tagStandard41h12.h>
#include <apriltag/tagStandard52h13.h>
#include <gtest/gtest.h>

#include <cstdint>

#include <algorithm>
#include <iterator>

namespace kt::synthetic {
namespace {

TEST(TagTextureTest, Tag36h11LayoutHasWhiteRingAndBlackBorder) {
  const TagPattern p = MakeTagPattern("tag36h11", 0);
  ASSERT_EQ(p.total_width, 10);
  ASSERT_EQ(p.width_at_border, 8);
  for (int k = 0; k < 10; ++k) {
    EXPECT_FALSE(p.IsBlack(k, 0));
    EXPECT_FALSE(p.IsBlack(k, 9));
    EXPECT_FALSE(p.IsBlack(0, k));
    EXPECT_FALSE(p.IsBlack(9, k));
  }
  for (int k = 1; k < 9; ++k) {
    EXPECT_TRUE(p.IsBlack(k, 1));
    EXPECT_TRUE(p.IsBlack(k, 8));
    EXPECT_TRUE(p.IsBlack(1, k));
    EXPECT_TRUE(p.IsBlack(8, k));
  }
}

TEST(TagTextureTest, DataBitsSpellTheCode) {
  // Independent read-back: walk the family's bit positions and rebuild the code from the cells.
  apriltag_family_t* fam = tag36h11_create();
  for (int id : {0, 1, 17, 586}) {
    const TagPattern p = MakeTagPattern("tag36h11", id);
    std::uint64_t code = 0;
    for (std::uint32_t i = 0; i < fam->nbits; ++i) {
      code = (code << 1) | (p.IsBlack(fam->bit_x[i] + 1, fam->bit_y[i] + 1) ? 0u : 1u);
    }
    EXPECT_EQ(code, fam->codes[id]) << id;
  }
  tag36h11_destroy(fam);
}

// Kalibr's tags, built independently of vision's family table: tag36h11 with every bit one cell
// further in and the quad two cells wider.
apriltag_family_t* KalibrTag36h11Create() {
  apriltag_family_t* f = tag36h11_create();
  for (std::uint32_t i = 0; i < f->nbits; ++i) {
    ++f->bit_x[i];
    ++f->bit_y[i];
  }
  f->width_at_border += 2;
  f->total_width += 2;
  return f;
}

TEST(TagTextureTest, MatchesApriltagToImageForEveryFamily) {
  struct Fam {
    const char* name;
    apriltag_family_t* (*create)();
    void (*destroy)(apriltag_family_t*);
  };
  const Fam fams[] = {
      {"tag36h11", tag36h11_create, tag36h11_destroy},
      {"tag36h10", tag36h10_create, tag36h10_destroy},
      {"tag25h9", tag25h9_create, tag25h9_destroy},
      {"tag16h5", tag16h5_create, tag16h5_destroy},
      {"tagCircle21h7", tagCircle21h7_create, tagCircle21h7_destroy},
      {"tagCircle49h12", tagCircle49h12_create, tagCircle49h12_destroy},
      {"tagCustom48h12", tagCustom48h12_create, tagCustom48h12_destroy},
      {"tagStandard41h12", tagStandard41h12_create, tagStandard41h12_destroy},
      {"tagStandard52h13", tagStandard52h13_create, tagStandard52h13_destroy},
      {"tag36h11b2", KalibrTag36h11Create, tag36h11_destroy},
  };
  ASSERT_EQ(TagFamilyNames().size(), std::size(fams));
  for (const Fam& f : fams) {
    apriltag_family_t* fam = f.create();
    const int n = static_cast<int>(fam->ncodes);
    EXPECT_EQ(TagFamilySize(f.name), n);
    int checked = 0;
    for (int id = 0; id < n; id += std::max(1, n / 40)) {
      const TagPattern p = MakeTagPattern(f.name, id);
      image_u8_t* im = apriltag_to_image(fam, id);
      ASSERT_EQ(im->width, p.total_width) << f.name;
      ASSERT_EQ(im->height, p.total_width) << f.name;
      EXPECT_EQ(p.width_at_border, fam->width_at_border);
      for (int r = 0; r < im->height; ++r) {
        for (int c = 0; c < im->width; ++c) {
          const bool black = im->buf[r * im->stride + c] == 0;
          ASSERT_EQ(p.IsBlack(c, r), black) << f.name << " id " << id << " cell " << c << "," << r;
        }
      }
      image_u8_destroy(im);
      ++checked;
    }
    EXPECT_GE(checked, std::min(n, 20)) << f.name;
    f.destroy(fam);
  }
}

TEST(TagTextureTest, CellMappingFollowsTheTagFrame) {
  const TagPattern p = MakeTagPattern("tag36h11", 3);
  const double size = 0.08;  // black square 8 cm → 1 cm cells, pattern 10 cm
  EXPECT_DOUBLE_EQ(p.CellSize(size), 0.01);
  EXPECT_DOUBLE_EQ(p.HalfExtent(size), 0.05);
  // Corner 0 (−h, −h) is the top-left corner of the black square: cell (1, 1) just inside.
  const auto c = TagCorners(size);
  EXPECT_EQ(c[0], Eigen::Vector2d(-0.04, -0.04));
  EXPECT_EQ(c[2], Eigen::Vector2d(0.04, 0.04));
  auto cell = p.CellAt(c[0].x() + 1e-9, c[0].y() + 1e-9, size);
  ASSERT_TRUE(cell);
  EXPECT_EQ((*cell)[0], 1);
  EXPECT_EQ((*cell)[1], 1);
  cell = p.CellAt(c[0].x() - 1e-9, c[0].y() + 1e-9, size);
  ASSERT_TRUE(cell);
  EXPECT_EQ((*cell)[0], 0);
  cell = p.CellAt(0.0499, -0.0499, size);  // top-right cell
  ASSERT_TRUE(cell);
  EXPECT_EQ((*cell)[0], 9);
  EXPECT_EQ((*cell)[1], 0);
  EXPECT_FALSE(p.CellAt(0.0501, 0.0, size));
  EXPECT_FALSE(p.CellAt(0.0, -0.0501, size));
}

TEST(TagTextureTest, RejectsUnknownFamilyAndBadIds) {
  EXPECT_THROW(MakeTagPattern("tag99h1", 0), Error);
  EXPECT_THROW(MakeTagPattern("tag36h11", -1), Error);
  EXPECT_THROW(MakeTagPattern("tag36h11", 587), Error);
  EXPECT_NO_THROW(MakeTagPattern("tag36h11", 586));
  EXPECT_EQ(TagFamilySize("tag36h11"), 587);
  EXPECT_THROW(MakeTagObject(MakeTagPattern("tag36h11", 0), 0.0, Eigen::Matrix3d::Identity(),
                             Eigen::Vector3d::Zero()),
               Error);
}

}  // namespace
}  // namespace kt::synthetic
