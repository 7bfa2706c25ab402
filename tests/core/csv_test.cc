#include "kinetrace/core/io/csv.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/trc.h"
#include "test_support.h"

namespace kt {
namespace {

// 15 significant digits: half a unit in the 15th digit is ≤ 5e-15 relative; plus the rounding of
// the unit conversion (≤ 1 ulp, 2.2e-16 relative).
constexpr double kPrintedPrecision = 5e-15 + 2.3e-16;

MarkerTrajectories MakeSample() {
  MarkerTrajectories data(5, {"R.ASIS", "left,knee \"lat\"", "Toe"},
                          TimeBase::Constant(120.0, 1.5));
  for (std::size_t f = 0; f < 5; ++f) {
    for (std::size_t m = 0; m < 3; ++m) {
      const double s = static_cast<double>(f * 3 + m + 1);
      data.SetSample(f, m, Eigen::Vector3d(0.1 * s + 1.0 / 3.0, -std::sqrt(s), 2.5e-4 * s),
                     m == 1 ? MarkerTrajectories::kUnknownResidual : 1.1e-3 * s,
                     (std::uint64_t{1} << (f + m)) | (std::uint64_t{1} << 63));
    }
  }
  data.SetMissing(0, 0);
  data.SetMissing(4, 2);
  return data;
}

void ExpectSame(const MarkerTrajectories& a, const MarkerTrajectories& b, double rel,
                bool residuals, bool masks) {
  ASSERT_EQ(a.num_frames(), b.num_frames());
  ASSERT_EQ(a.marker_names(), b.marker_names());
  for (std::size_t f = 0; f < a.num_frames(); ++f) {
    for (std::size_t m = 0; m < a.num_markers(); ++m) {
      ASSERT_EQ(a.valid(f, m), b.valid(f, m)) << f << " " << m;
      if (!a.valid(f, m)) continue;
      for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(b.position(f, m)[k], a.position(f, m)[k], rel * std::abs(a.position(f, m)[k]));
      }
      if (residuals) {
        if (std::isnan(a.residual(f, m))) {
          EXPECT_TRUE(std::isnan(b.residual(f, m)));
        } else {
          EXPECT_NEAR(b.residual(f, m), a.residual(f, m), rel * a.residual(f, m));
        }
      }
      if (masks) {
        EXPECT_EQ(b.camera_mask(f, m), a.camera_mask(f, m));
      }
    }
  }
}

TEST(Csv, WritesTheDocumentedLayout) {
  MarkerTrajectories data(2, {"A", "B"}, TimeBase::Constant(50.0, 0.1));
  data.SetSample(0, 0, Eigen::Vector3d(1.0, 0.002, -0.5), 0.0012, 6);
  data.SetSample(1, 1, Eigen::Vector3d(0.25, 0.0, 3.0));
  CsvWriteOptions options;
  options.include_camera_masks = true;
  EXPECT_EQ(SerializeTrajectoriesCsv(data, options),
            "frame,time_s,A_x_mm,A_y_mm,A_z_mm,A_residual_mm,A_cameras,"
            "B_x_mm,B_y_mm,B_z_mm,B_residual_mm,B_cameras\n"
            "1,0.1,1000,2,-500,1.2,6,,,,,\n"
            "2,0.12,,,,,,250,0,3000,,0\n");
  options.unit = LengthUnit::kMetre;
  options.include_residuals = false;
  options.include_camera_masks = false;
  options.delimiter = ';';
  EXPECT_EQ(SerializeTrajectoriesCsv(data, options),
            "frame;time_s;A_x_m;A_y_m;A_z_m;B_x_m;B_y_m;B_z_m\n"
            "1;0.1;1;0.002;-0.5;;;\n"
            "2;0.12;;;;0.25;0;3\n");
  options.delimiter = '|';
  EXPECT_THROW(SerializeTrajectoriesCsv(data, options), Error);
}

TEST(Csv, RoundTripWithResidualsMasksAndQuotedNames) {
  const MarkerTrajectories data = MakeSample();
  CsvWriteOptions options;
  options.include_camera_masks = true;
  const std::string text = SerializeTrajectoriesCsv(data, options);
  EXPECT_NE(text.find(",\"left,knee \"\"lat\"\"_x_mm\","), std::string::npos);
  const MarkerTrajectories back = ParseTrajectoriesCsv(text, "round.csv");
  EXPECT_EQ(back.source_unit(), LengthUnit::kMillimetre);
  ExpectSame(data, back, kPrintedPrecision, true, true);
  ASSERT_TRUE(back.time_base().is_constant());
  EXPECT_NEAR(back.time_base().rate_hz(), 120.0, 1e-9);
  EXPECT_NEAR(back.time_base().start_time_s(), 1.5, 1e-15);
}

TEST(Csv, RoundTripTabsMetresAndExplicitTimes) {
  MarkerTrajectories data = MakeSample();
  data.set_time_base(TimeBase::Explicit({0.0, 0.1, 0.15, 0.3, 0.31}));
  CsvWriteOptions options;
  options.unit = LengthUnit::kMetre;
  options.delimiter = '\t';
  options.include_residuals = false;
  testing::TempDir dir;
  const std::string path = dir.file("t.csv");
  WriteTrajectoriesCsv(path, data, options);
  const MarkerTrajectories back = ReadTrajectoriesCsv(path);
  EXPECT_EQ(back.source_unit(), LengthUnit::kMetre);
  ExpectSame(data, back, kPrintedPrecision, false, false);
  EXPECT_TRUE(std::isnan(back.residual(1, 0)));
  ASSERT_FALSE(back.time_base().is_constant());
  EXPECT_EQ(back.time_base().timestamps_s(), data.time_base().timestamps_s());
}

TEST(Csv, ReferenceTrcThroughCsv) {
  const MarkerTrajectories trc = ReadTrc(
      testing::SharedData("opensim/gait2354_synthetic/subject01_synthetic_marker_data.trc"));
  const MarkerTrajectories back =
      ParseTrajectoriesCsv(SerializeTrajectoriesCsv(trc), "reference.csv");
  ExpectSame(trc, back, kPrintedPrecision, true, false);
  EXPECT_NEAR(back.position(0, 0).x(), 0.67076, 1e-15);
  EXPECT_NEAR(back.time_base().rate_hz(), 60.0, 1e-9);
}

TEST(Csv, RejectsMalformedInput) {
  struct Case {
    const char* text;
    int line;
  };
  const Case cases[] = {
      {"", 1},
      {"time_s,frame\n", 1},
      {"frame,time_s,A_x_mm,A_y_mm\n", 1},         // z column missing
      {"frame,time_s,A_x_mm,A_y_mm,A_z_m\n", 1},   // mixed units
      {"frame,time_s,A_x_in,A_y_in,A_z_in\n", 1},  // unknown unit
      {"frame,time_s,A_x_mm,A_y_mm,A_z_mm\n1,0,1,2,3\n2,0.1,1,2\n", 3},
      {"frame,time_s,A_x_mm,A_y_mm,A_z_mm\n1,0,1,2,3\n2,0.1,1,,3\n", 3},
      {"frame,time_s,A_x_mm,A_y_mm,A_z_mm\n1,0,1,2,3\n2,0.1,1,x,3\n", 3},
      {"frame,time_s,A_x_mm,A_y_mm,A_z_mm\n1,0,1,2,3\n2,0,1,2,3\n", 3},  // time not increasing
      {"frame,time_s,\"A_x_mm,A_y_mm,A_z_mm\n", 1},                      // unterminated quote
  };
  for (const Case& c : cases) {
    try {
      ParseTrajectoriesCsv(c.text, "bad.csv");
      ADD_FAILURE() << "no error for: " << c.text;
    } catch (const Error& e) {
      EXPECT_EQ(e.file(), "bad.csv");
      ASSERT_TRUE(e.line().has_value()) << e.what();
      EXPECT_EQ(*e.line(), c.line) << e.what();
      EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
    }
  }
}

TEST(Csv, ShortRowsWithManyColumnsDoNotAllocateByTheHeader) {
  std::string text = "frame,time_s";
  for (int m = 0; m < 2000; ++m) {
    const std::string n = std::to_string(m);
    text += ",m" + n + "_x_mm,m" + n + "_y_mm,m" + n + "_z_mm";
  }
  text += "\n";
  for (int r = 0; r < 20000; ++r) {
    text += "1,";
    text += std::to_string(r);
    text += '\n';
  }
  try {
    ParseTrajectoriesCsv(text, "wide.csv");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    ASSERT_TRUE(e.line().has_value());
    EXPECT_EQ(*e.line(), 2);
  }
}

}  // namespace
}  // namespace kt
