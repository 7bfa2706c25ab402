// The missing-value rule of the sample-data readers (README "Missing values"): an empty cell or
// NaN (any case or sign) is a missing sample; infinity and numbers that overflow a double are
// errors naming the file, the line (or byte for C3D) and the column or label. MOT keeps NaN as
// a value. The calibration readers (parameters only) are tested in calibration_io_test.cc.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <string>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/csv.h"
#include "kinetrace/core/io/csv_table.h"
#include "kinetrace/core/io/mot.h"
#include "kinetrace/core/io/trc.h"

namespace kt {
namespace {

// Expects `parse` to throw kBadInput naming `file`, `line` and every string of `names`.
void ExpectBadCell(const std::function<void()>& parse, const std::string& file, int line,
                   const std::vector<std::string>& names) {
  try {
    parse();
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kBadInput) << e.what();
    EXPECT_EQ(e.file(), file) << e.what();
    EXPECT_EQ(e.line(), line) << e.what();
    for (const std::string& name : names) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << name << ": " << e.what();
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Marker CSV.

constexpr char kCsvHead[] = "frame,time_s,A_x_mm,A_y_mm,A_z_mm,A_residual_mm\n1,0,1,2,3,0.5\n";

TEST(MissingValueRule, MarkerCsvNaNIsAMissingSample) {
  for (const char* nan : {"nan", "NaN", "-nan", "NAN"}) {
    const std::string text = std::string(kCsvHead) + "2,0.01," + nan + "," + nan + "," + nan +
                             ",\n3,0.02,1," + nan + ",3,\n4,0.03,4,5,6," + nan + "\n";
    const MarkerTrajectories d = ParseTrajectoriesCsv(text, "m.csv");
    ASSERT_EQ(d.num_frames(), 4u) << nan;
    EXPECT_TRUE(d.valid(0, 0));
    EXPECT_FALSE(d.valid(1, 0)) << nan;
    EXPECT_FALSE(d.valid(2, 0)) << nan;  // NaN in one of x, y, z
    EXPECT_TRUE(d.valid(3, 0));
    EXPECT_TRUE(std::isnan(d.residual(3, 0)));  // a NaN residual is unknown
  }
}

TEST(MissingValueRule, MarkerCsvInfinityAndOverflowAreErrorsNamingLineAndColumn) {
  for (const char* bad : {"inf", "-Infinity", "1e999"}) {
    const std::string text = std::string(kCsvHead) + "2,0.01,1," + bad + ",3,\n";
    ExpectBadCell([&] { ParseTrajectoriesCsv(text, "m.csv"); }, "m.csv", 3,
                  {"column 4", "A_y_mm", bad});
  }
  ExpectBadCell(
      [&] { ParseTrajectoriesCsv(std::string(kCsvHead) + "2,0.01,1,2,3,inf\n", "m.csv"); }, "m.csv",
      3, {"column 6", "A_residual_mm", "infinite"});
}

// ---------------------------------------------------------------------------------------------
// Signal CSV (the `smooth` command's table).

TEST(MissingValueRule, SignalCsvNaNIsMissing) {
  const Table t = ParseCsvTable("t,a,b\n0,1,nan\n0.01,-nan,\n0.02,NaN,2\n", "s.csv");
  ASSERT_EQ(t.num_rows(), 3u);
  EXPECT_TRUE(std::isnan(t.values(0, 2)));
  EXPECT_TRUE(std::isnan(t.values(1, 1)));
  EXPECT_TRUE(std::isnan(t.values(1, 2)));
  EXPECT_TRUE(std::isnan(t.values(2, 1)));
  EXPECT_EQ(t.values(2, 2), 2.0);
}

TEST(MissingValueRule, SignalCsvInfinityAndOverflowAreErrorsNamingLineAndColumn) {
  for (const char* bad : {"inf", "-inf", "Infinity", "1e400"}) {
    ExpectBadCell([&] { ParseCsvTable(std::string("t,knee\n0,1\n0.01,") + bad + "\n", "s.csv"); },
                  "s.csv", 3, {"column 2", "knee", bad});
  }
}

// ---------------------------------------------------------------------------------------------
// TRC.

std::string Trc(const std::string& row2) {
  return "PathFileType\t4\t(X/Y/Z)\tt.trc\n"
         "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n"
         "100\t100\t2\t1\tmm\n"
         "Frame#\tTime\tA\t\t\n"
         "\t\tX1\tY1\tZ1\n"
         "\n"
         "1\t0\t1\t2\t3\n"
         "2\t0.01\t" +
         row2 + "\n";
}

TEST(MissingValueRule, TrcNaNIsAMissingSample) {
  for (const char* row : {"nan\tnan\tnan", "1\t-nan\t3", "NaN\t\t"}) {
    const MarkerTrajectories d = ParseTrc(Trc(row), "t.trc");
    ASSERT_EQ(d.num_frames(), 2u);
    EXPECT_TRUE(d.valid(0, 0));
    EXPECT_FALSE(d.valid(1, 0)) << row;
  }
}

TEST(MissingValueRule, TrcInfinityAndOverflowAreErrorsNamingLineAndMarker) {
  for (const char* bad : {"inf", "-infinity", "1e999"}) {
    ExpectBadCell([&] { ParseTrc(Trc(std::string("1\t") + bad + "\t3"), "t.trc"); }, "t.trc", 8,
                  {"column 4", "A Y", bad});
  }
}

// ---------------------------------------------------------------------------------------------
// MOT / STO: NaN stays a value (kinetrace writes it for undetermined coordinates).

constexpr char kMotHead[] =
    "Coordinates\nversion=1\nnRows=2\nnColumns=2\ninDegrees=yes\nendheader\n"
    "time\tknee\n0\t1\n";

TEST(MissingValueRule, MotReadsNaNAsNaN) {
  const Table t = ParseMot(std::string(kMotHead) + "0.01\t-nan\n", "c.mot");
  ASSERT_EQ(t.num_rows(), 2u);
  EXPECT_TRUE(std::isnan(t.values(1, 1)));
}

TEST(MissingValueRule, MotInfinityAndOverflowAreErrorsNamingLineAndColumn) {
  for (const char* bad : {"inf", "-Inf", "1e999"}) {
    ExpectBadCell([&] { ParseMot(std::string(kMotHead) + "0.01\t" + bad + "\n", "c.mot"); },
                  "c.mot", 9, {"column 2", "knee", bad});
  }
}

// ---------------------------------------------------------------------------------------------
// C3D (float storage): a NaN coordinate is a missing point; an infinite coordinate of a point
// the residual word marks valid is an error naming the frame, the point and the byte.

// A float C3D of two frames of one marker "A", with frame 2's x replaced by `x2`; *x2_at
// receives the byte offset of that float.
std::string C3dWithX2(float x2, std::size_t* x2_at) {
  MarkerTrajectories data(2, {"A"}, TimeBase::Constant(100.0));
  data.SetSample(0, 0, Eigen::Vector3d(0.1, 0.2, 0.3), 0.001, 1);
  data.SetSample(1, 0, Eigen::Vector3d(0.1, 0.2, 0.3), 0.001, 1);
  std::string bytes = SerializeC3d(data);
  const C3dFile parsed = ParseC3d(bytes, "w.c3d");
  *x2_at = static_cast<std::size_t>(parsed.data_start_block - 1) * 512 + 16;  // 16 B per point
  std::memcpy(&bytes[*x2_at], &x2, sizeof x2);
  return bytes;
}

TEST(MissingValueRule, C3dNaNCoordinateIsAMissingPoint) {
  std::size_t at = 0;
  const C3dFile f = ParseC3d(C3dWithX2(std::nanf(""), &at), "n.c3d");
  EXPECT_TRUE(f.data.valid(0, 0));
  EXPECT_FALSE(f.data.valid(1, 0));
}

TEST(MissingValueRule, C3dInfiniteCoordinateIsAnErrorNamingFramePointAndByte) {
  std::size_t at = 0;
  const std::string bytes = C3dWithX2(-INFINITY, &at);
  try {
    ParseC3d(bytes, "i.c3d");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
    EXPECT_EQ(e.file(), "i.c3d");
    EXPECT_EQ(e.byte_offset(), static_cast<std::int64_t>(at)) << e.what();
    EXPECT_NE(std::string(e.what()).find("frame 2, point A"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("infinite"), std::string::npos) << e.what();
  }
}

// A float C3D of one marker and one analog channel "F1" (analog rate = frame rate, 2 frames).
std::string C3dWithAnalog(std::size_t* data_at) {
  MarkerTrajectories data(2, {"A"}, TimeBase::Constant(100.0));
  data.SetSample(0, 0, Eigen::Vector3d(0.1, 0.2, 0.3), 0.001, 1);
  data.SetSample(1, 0, Eigen::Vector3d(0.1, 0.2, 0.3), 0.001, 1);
  data.analog.rate_hz = 100.0;
  data.analog.labels = {"F1"};
  data.analog.units = {"N"};
  data.analog.descriptions = {""};
  data.analog.samples = Eigen::MatrixXd::Constant(2, 1, 5.0);
  const std::string bytes = SerializeC3d(data);
  *data_at = static_cast<std::size_t>(ParseC3d(bytes, "w.c3d").data_start_block - 1) * 512;
  return bytes;
}

TEST(MissingValueRule, C3dAnalogNaNIsKeptAndInfinityIsAnError) {
  std::size_t data_at = 0;
  std::string bytes = C3dWithAnalog(&data_at);
  const std::size_t analog2_at = data_at + 20 + 16;  // frame 2: 16 B of point, then the sample
  const float nan = std::nanf("");
  std::memcpy(&bytes[analog2_at], &nan, sizeof nan);
  EXPECT_TRUE(std::isnan(ParseC3d(bytes, "a.c3d").data.analog.samples(1, 0)));
  const float inf = INFINITY;
  std::memcpy(&bytes[analog2_at], &inf, sizeof inf);
  try {
    ParseC3d(bytes, "a.c3d");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.byte_offset(), static_cast<std::int64_t>(analog2_at)) << e.what();
    EXPECT_NE(std::string(e.what()).find("frame 2, analog channel F1"), std::string::npos)
        << e.what();
  }
}

TEST(MissingValueRule, C3dNonFiniteAnalogScaleIsAnError) {
  std::size_t data_at = 0;
  std::string bytes = C3dWithAnalog(&data_at);
  // The GEN_SCALE record: name length, group id, name, 2-byte offset, type, 0 dimensions, float.
  const std::size_t name_at = bytes.find("GEN_SCALE");
  ASSERT_NE(name_at, std::string::npos);
  const std::size_t value_at = name_at + 9 + 4;
  float one = 0.0f;
  std::memcpy(&one, &bytes[value_at], sizeof one);
  ASSERT_EQ(one, 1.0f);
  const float nan = std::nanf("");
  std::memcpy(&bytes[value_at], &nan, sizeof nan);
  try {
    ParseC3d(bytes, "g.c3d");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.file(), "g.c3d");
    EXPECT_NE(std::string(e.what()).find("ANALOG:GEN_SCALE is nan"), std::string::npos) << e.what();
  }
}

// The writers print 15 digits; the largest doubles must still read back (15 digits of DBL_MAX
// would be 1.79769313486232e308, beyond it).
TEST(MissingValueRule, WrittenExtremesReadBack) {
  Table t;
  t.column_labels = {"t", "a"};
  t.values.resize(2, 2);
  t.values << 0.0, std::numeric_limits<double>::max(), 1.0, -std::numeric_limits<double>::max();
  const Table back = ParseCsvTable(SerializeCsvTable(t), "x.csv");
  EXPECT_EQ(back.values(0, 1), std::numeric_limits<double>::max());
  EXPECT_EQ(back.values(1, 1), -std::numeric_limits<double>::max());
}

}  // namespace
}  // namespace kt
