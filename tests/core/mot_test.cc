#include "kinetrace/core/io/mot.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "test_support.h"

namespace kt {
namespace {

const char kReferenceMot[] = "opensim/gait2354_synthetic/std_subject01_walk1_ik.mot";

TEST(Mot, ReadsSimmStyleReferenceFile) {
  const Table table = ReadMot(testing::SharedData(kReferenceMot));
  EXPECT_EQ(table.name, "first trial");
  // The header says nRows=73, nColumns=24 (and datarows 73, datacolumns 24).
  ASSERT_EQ(table.num_rows(), 73u);
  ASSERT_EQ(table.num_columns(), 24u);
  EXPECT_EQ(table.HeaderValue("nRows"), "73");
  EXPECT_EQ(table.HeaderValue("ncolumns"), "24");
  EXPECT_FALSE(table.in_degrees.has_value());  // SIMM style: no inDegrees line
  EXPECT_EQ(table.column_labels[0], "time");
  EXPECT_EQ(table.column_labels[1], "pelvis_tilt");
  EXPECT_EQ(table.column_labels[2], "pelvis_list");
  EXPECT_EQ(table.column_labels[23], "mtp_angle_l");
  EXPECT_EQ(table.column("knee_angle_r"), 10u);
  EXPECT_FALSE(table.FindColumn("no_such_coordinate").has_value());
  EXPECT_THROW(table.column("no_such_coordinate"), Error);
  // Values as printed in the file.
  EXPECT_EQ(table.values(0, 0), 0.4);
  EXPECT_EQ(table.values(0, 1), 5.21211788);
  EXPECT_EQ(table.values(0, 7), 19.67986891);
  EXPECT_EQ(table.values(1, 0), 0.417);
  EXPECT_EQ(table.values(1, 7), 20.1704694);
  EXPECT_EQ(table.values(72, 0), 1.6);
  EXPECT_EQ(table.values(72, 1), 6.35307847);
  EXPECT_EQ(table.values(72, 21), -6.18559707);
  EXPECT_EQ(table.values(72, 23), 0.0);
}

TEST(Mot, ReadsOpenSim4StyleWithCrlfAndBlankSeparatedLabels) {
  const std::string text =
      "Coordinates\r\n"
      "version=1\r\n"
      "nRows=2\r\n"
      "nColumns=3\r\n"
      "inDegrees=no\r\n"
      "\r\n"
      "Units are S.I. units (second, meters, Newtons, ...)\r\n"
      "endheader\r\n"
      "time   hip_flexion_r  knee_angle_r\r\n"
      "      0.00000000\t  0.50000000\t -1.25\r\n"
      "      0.01000000\t  +0.5e-1\t -nan\r\n";
  const Table table = ParseMot(text, "c.sto");
  EXPECT_EQ(table.name, "Coordinates");
  ASSERT_EQ(table.header.size(), 4u);
  EXPECT_EQ(table.header[0], (std::pair<std::string, std::string>{"version", "1"}));
  EXPECT_EQ(table.header[3], (std::pair<std::string, std::string>{"inDegrees", "no"}));
  ASSERT_TRUE(table.in_degrees.has_value());
  EXPECT_FALSE(*table.in_degrees);
  EXPECT_EQ(table.column_labels,
            (std::vector<std::string>{"time", "hip_flexion_r", "knee_angle_r"}));
  ASSERT_EQ(table.num_rows(), 2u);
  EXPECT_EQ(table.values(0, 1), 0.5);
  EXPECT_EQ(table.values(0, 2), -1.25);
  EXPECT_EQ(table.values(1, 0), 0.01);
  EXPECT_EQ(table.values(1, 1), 0.05);
  EXPECT_TRUE(std::isnan(table.values(1, 2)));
}

Table MarkerErrorTable() {
  Table table;
  table.name = "IK marker errors";
  table.column_labels = {"time", "total_squared_error", "marker_error_RMS", "marker_error_max"};
  table.values.resize(3, 4);
  table.values << 0.4, 1.234567e-6, 0.000199530829, 0.00047123, 0.4166666666666667, 9.87654321e-7,
      0.000178493, 0.000412, 0.43333333333333335, 1.0e-6, 0.00017960530, 0.00039999;
  return table;
}

TEST(Mot, IkMarkerErrorTableRoundTrip) {
  const Table table = MarkerErrorTable();
  const std::string text = SerializeMot(table);
  EXPECT_EQ(text.substr(0, text.find("0.4\t")),
            "IK marker errors\nversion=1\nnRows=3\nnColumns=4\nendheader\n"
            "time\ttotal_squared_error\tmarker_error_RMS\tmarker_error_max\n");
  const Table back = ParseMot(text, "errors.sto");
  EXPECT_EQ(back.name, table.name);
  EXPECT_EQ(back.column_labels, table.column_labels);
  EXPECT_FALSE(back.in_degrees.has_value());
  ASSERT_EQ(back.values.rows(), 3);
  ASSERT_EQ(back.values.cols(), 4);
  for (Eigen::Index r = 0; r < 3; ++r) {
    for (Eigen::Index c = 0; c < 4; ++c) {
      EXPECT_NEAR(back.values(r, c), table.values(r, c), 1e-15 * std::abs(table.values(r, c)));
    }
  }
  EXPECT_EQ(back.values(1, back.column("marker_error_max")), 0.000412);
}

TEST(Mot, RoundTripIsBitExactWith17DigitsAndKeepsHeader) {
  Table table = MarkerErrorTable();
  table.in_degrees = true;
  table.header = {{"version", "1"}, {"nRows", "999"}, {"DataType", "double"}, {"inDegrees", "no"}};
  table.values(2, 3) = std::numeric_limits<double>::quiet_NaN();
  MotWriteOptions options;
  options.significant_digits = 17;
  const std::string text = SerializeMot(table, options);
  EXPECT_NE(text.find("nRows=3\nnColumns=4\ninDegrees=yes\nDataType=double\nendheader\n"),
            std::string::npos);
  const Table back = ParseMot(text, "exact.mot");
  ASSERT_TRUE(back.in_degrees.has_value());
  EXPECT_TRUE(*back.in_degrees);
  EXPECT_EQ(back.HeaderValue("DataType"), "double");
  for (Eigen::Index r = 0; r < 3; ++r) {
    for (Eigen::Index c = 0; c < 4; ++c) {
      if (r == 2 && c == 3) {
        EXPECT_TRUE(std::isnan(back.values(r, c)));
      } else {
        EXPECT_EQ(back.values(r, c), table.values(r, c));
      }
    }
  }
}

TEST(Mot, ReferenceRoundTripThroughWriter) {
  const Table table = ReadMot(testing::SharedData(kReferenceMot));
  testing::TempDir dir;
  const std::string path = dir.file("ik.mot");
  WriteMot(path, table);
  const std::string text = ReadFileToString(path);
  EXPECT_EQ(text.substr(0, text.find("endheader")),
            "first trial\nversion=1\nnRows=73\nnColumns=24\n");
  const Table back = ReadMot(path);
  EXPECT_EQ(back.column_labels, table.column_labels);
  EXPECT_EQ(back.values, table.values);  // the file's 8-decimal values print back exactly
}

TEST(Mot, WriterRejectsInconsistentTables) {
  Table table = MarkerErrorTable();
  table.column_labels.pop_back();
  EXPECT_THROW(SerializeMot(table), Error);
  table = MarkerErrorTable();
  table.column_labels[1] = "two words";
  EXPECT_THROW(SerializeMot(table), Error);
  table = MarkerErrorTable();
  table.name = "a\nb";
  EXPECT_THROW(SerializeMot(table), Error);
  table = MarkerErrorTable();
  EXPECT_THROW(WriteMot(testing::TempDir().file("no/such/folder/x.mot"), table), Error);
}

}  // namespace
}  // namespace kt
