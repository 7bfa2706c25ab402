// Malformed TRC and MOT/STO inputs: each must throw kt::Error (kBadInput) naming the file and
// the offending line, without crashing or allocating by an absurd header count.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/mot.h"
#include "kinetrace/core/io/trc.h"

namespace kt {
namespace {

struct Case {
  std::string name;
  std::string text;
  int line;                  // expected 1-based line of the error
  std::string message_part;  // expected substring of the message
};

const std::string kKeys =
    "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\t"
    "OrigNumFrames\n";

// A valid 2-marker, 3-frame TRC; data rows are lines 7, 8, 9.
std::string Trc(const std::string& values_line, const std::string& row8,
                const std::string& labels = "Frame#\tTime\tA\t\t\tB\t\t\t\n",
                const std::string& xyz = "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\t\n") {
  return "PathFileType\t4\t(X/Y/Z)\tt.trc\n" + kKeys + values_line + labels + xyz + "\n" +
         "1\t0.00\t1\t2\t3\t4\t5\t6\n" + row8 + "3\t0.02\t1\t2\t3\t4\t5\t6\n";
}
const std::string kValues = "100\t100\t3\t2\tmm\t100\t1\t3\n";
const std::string kRow8 = "2\t0.01\t1\t2\t3\t4\t5\t6\n";

std::vector<Case> TrcCases() {
  std::vector<Case> cases = {
      {"empty", "", 1, "empty"},
      {"blank", "\n\n", 1, "empty"},
      {"not_trc", "hello\tworld\n", 1, "PathFileType"},
      {"only_first_line", "PathFileType\t4\t(X/Y/Z)\tt.trc\n", 2, "key line"},
      {"no_values", "PathFileType\t4\t(X/Y/Z)\tt.trc\n" + kKeys, 3, "values"},
      {"no_label_line", "PathFileType\t4\t(X/Y/Z)\tt.trc\n" + kKeys + kValues, 4, "Frame#"},
      {"header_only",
       "PathFileType\t4\t(X/Y/Z)\tt.trc\n" + kKeys + kValues + "Frame#\tTime\tA\t\t\tB\t\t\t\n" +
           "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\t\n\n",
       3, "NumFrames is 3 but the file has 0 data rows"},
      {"row_one_cell_short", Trc(kValues, "2\t0.01\t1\t2\t3\t4\t5\n"), 8, "ends inside marker 2"},
      {"row_cell_dropped_mid", Trc(kValues, "2\t0.01\t1\t3\t4\t5\t6\n"), 8, "ends inside marker"},
      {"row_one_cell_long", Trc(kValues, "2\t0.01\t1\t2\t3\t4\t5\t6\t7\n"), 8, "more than the 8"},
      {"non_numeric_cell", Trc(kValues, "2\t0.01\t1\t2\tabc\t4\t5\t6\n"), 8, "column 5"},
      {"number_with_junk", Trc(kValues, "2\t0.01\t1\t2\t3.0.1\t4\t5\t6\n"), 8, "not a number"},
      {"infinite_cell", Trc(kValues, "2\t0.01\t1\t2\tinf\t4\t5\t6\n"), 8, "infinite"},
      {"non_numeric_time", Trc(kValues, "2\tnoon\t1\t2\t3\t4\t5\t6\n"), 8, "time"},
      {"missing_time", Trc(kValues, "2\n"), 8, "time"},
      {"non_numeric_frame", Trc(kValues, "two\t0.01\t1\t2\t3\t4\t5\t6\n"), 8, "frame number"},
      {"time_goes_back", Trc(kValues, "2\t0.00\t1\t2\t3\t4\t5\t6\n"), 8, "previous row"},
      {"num_markers_too_big", Trc("100\t100\t3\t3\tmm\t100\t1\t3\n", kRow8), 4, "NumMarkers"},
      {"num_markers_too_small", Trc("100\t100\t3\t1\tmm\t100\t1\t3\n", kRow8), 4, "names 2"},
      {"num_markers_absurd", Trc("100\t100\t3\t4000000000\tmm\t100\t1\t3\n", kRow8), 4,
       "NumMarkers"},
      {"num_frames_too_big", Trc("100\t100\t4\t2\tmm\t100\t1\t3\n", kRow8), 3, "NumFrames is 4"},
      {"num_frames_absurd", Trc("100\t100\t999999999999999\t2\tmm\t100\t1\t3\n", kRow8), 3,
       "NumFrames"},
      {"num_frames_overflow", Trc("100\t100\t99999999999999999999999\t2\tmm\t100\t1\t3\n", kRow8),
       3, "whole number"},
      {"num_frames_negative", Trc("100\t100\t-3\t2\tmm\t100\t1\t3\n", kRow8), 3, "whole number"},
      {"unknown_unit", Trc("100\t100\t3\t2\tfurlong\t100\t1\t3\n", kRow8), 3, "unit"},
      {"bad_rate", Trc("fast\t100\t3\t2\tmm\t100\t1\t3\n", kRow8), 3, "DataRate"},
      {"values_count_mismatch", Trc("100\t100\t3\t2\tmm\t100\t1\n", kRow8), 3, "8 keys"},
      {"no_units_key",
       "PathFileType\t4\t(X/Y/Z)\tt.trc\nDataRate\tCameraRate\tNumFrames\tNumMarkers\n"
       "100\t100\t0\t0\n",
       2, "Units"},
      {"label_line_without_frame", Trc(kValues, kRow8, "Time\tA\t\t\tB\t\t\t\n"), 4, "Frame#"},
      {"xyz_line_count", Trc(kValues, kRow8, "Frame#\tTime\tA\t\t\tB\t\t\t\n", "\t\tX1\tY1\tZ1\n"),
       5, "X/Y/Z line"},
  };
  // Many markers and many one-cell rows: NumFrames × NumMarkers would be tens of millions of
  // samples although the rows hold none. Must be refused before allocating.
  std::string labels = "Frame#\tTime";
  for (int m = 0; m < 3000; ++m) labels += "\tm" + std::to_string(m) + "\t\t";
  std::string rows;
  for (int r = 0; r < 30000; ++r) rows += "1\t" + std::to_string(r) + "\n";
  cases.push_back({"rows_far_shorter_than_markers",
                   "PathFileType\t4\t(X/Y/Z)\tt.trc\n" + kKeys +
                       "100\t100\t30000\t3000\tmm\t100\t1" + "\t30000\n" + labels + "\n" + rows,
                   3, "far more"});
  return cases;
}

std::vector<Case> MotCases() {
  const std::string head = "Coordinates\nversion=1\nnRows=2\nnColumns=3\ninDegrees=yes\n";
  std::vector<Case> cases = {
      {"empty", "", 1, "empty"},
      {"blank", "  \n\t\n", 1, "empty"},
      {"no_endheader", "Coordinates\nversion=1\nnRows=2\ntime\ta\n0\t1\n", 5, "endheader"},
      {"no_labels", head + "endheader\n\n", 7, "label"},
      {"ncolumns_mismatch",
       "Coordinates\nversion=1\nnRows=2\nnColumns=4\nendheader\n"
       "time\ta\tb\n0\t1\t2\n0.1\t1\t2\n",
       4, "nColumns is 4"},
      {"datacolumns_mismatch",
       "trial\ndatacolumns 2\ndatarows 2\nendheader\n"
       "time\ta\tb\n0\t1\t2\n0.1\t1\t2\n",
       2, "datacolumns is 2"},
      {"nrows_mismatch", head + "endheader\ntime\ta\tb\n0\t1\t2\n", 3, "nRows is 2"},
      {"nrows_not_a_number", "x\nnRows=two\nendheader\ntime\n0\n", 2, "whole number"},
      {"in_degrees_bad", "x\ninDegrees=maybe\nendheader\ntime\n0\n", 2, "inDegrees"},
      {"non_numeric", head + "endheader\ntime\ta\tb\n0\t1\t2\n0.1\tone\t2\n", 9, "column 2"},
      {"row_short", head + "endheader\ntime\ta\tb\n0\t1\t2\n0.1\t1\n", 9, "has 2 values"},
      {"row_long", head + "endheader\ntime\ta\tb\n0\t1\t2\t3\n0.1\t1\t2\n", 8, "more than"},
      {"empty_label", head + "endheader\ntime\t\tb\n0\t1\t2\n0.1\t1\t2\n", 7, "empty label"},
  };
  // A wide label line and many one-value rows: refused without allocating rows × columns.
  std::string labels = "time";
  for (int c = 0; c < 5000; ++c) labels += "\tc" + std::to_string(c);
  std::string rows;
  for (int r = 0; r < 20000; ++r) rows += std::to_string(r) + "\n";
  cases.push_back(
      {"rows_far_shorter_than_labels", "x\nendheader\n" + labels + "\n" + rows, 4, "has 1 values"});
  return cases;
}

template <typename Parse>
void ExpectBadInput(const Case& c, const std::string& file, Parse parse) {
  SCOPED_TRACE(c.name);
  try {
    parse(c.text, file);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kBadInput) << e.what();
    EXPECT_EQ(e.file(), file) << e.what();
    ASSERT_TRUE(e.line().has_value()) << e.what();
    EXPECT_EQ(*e.line(), c.line) << e.what();
    EXPECT_NE(e.message().find(c.message_part), std::string::npos)
        << "message: " << e.message() << "\nexpected to contain: " << c.message_part;
    // what() names the file and the line.
    EXPECT_EQ(std::string(e.what()).rfind(file + ":" + std::to_string(c.line) + ": ", 0), 0u)
        << e.what();
  }
}

TEST(TableMalformed, TrcCasesThrowWithFileAndLine) {
  for (const Case& c : TrcCases()) {
    ExpectBadInput(c, "bad_" + c.name + ".trc",
                   [](const std::string& text, const std::string& file) { ParseTrc(text, file); });
    EXPECT_THROW(ParseTrc(c.text, "x.trc"), Error);
  }
}

TEST(TableMalformed, MotCasesThrowWithFileAndLine) {
  for (const Case& c : MotCases()) {
    ExpectBadInput(c, "bad_" + c.name + ".mot",
                   [](const std::string& text, const std::string& file) { ParseMot(text, file); });
    EXPECT_THROW(ParseMot(c.text, "x.mot"), Error);
  }
}

// The valid bases of the cases above parse: the errors come from the one defect in each case.
TEST(TableMalformed, ValidBasesParse) {
  const MarkerTrajectories trc = ParseTrc(Trc(kValues, kRow8), "ok.trc");
  EXPECT_EQ(trc.num_frames(), 3u);
  EXPECT_EQ(trc.num_markers(), 2u);
  EXPECT_EQ(trc.position(1, 1), Eigen::Vector3d(0.004, 0.005, 0.006));
  const Table mot = ParseMot(
      "Coordinates\nversion=1\nnRows=2\nnColumns=3\ninDegrees=yes\nendheader\ntime\ta\tb\n"
      "0\t1\t2\n0.1\t1\t2\n",
      "ok.mot");
  EXPECT_EQ(mot.num_rows(), 2u);
  EXPECT_EQ(mot.values(1, 0), 0.1);
}

}  // namespace
}  // namespace kt
