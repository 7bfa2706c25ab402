#include "kinetrace/core/io/trc.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "test_support.h"

namespace kt {
namespace {

const char kReferenceTrc[] = "opensim/gait2354_synthetic/subject01_synthetic_marker_data.trc";

std::vector<std::string> SplitLines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) lines.push_back(line);
  return lines;
}

std::vector<std::string> SplitTabs(const std::string& line) {
  std::vector<std::string> cells;
  std::size_t start = 0;
  while (true) {
    const std::size_t tab = line.find('\t', start);
    cells.push_back(line.substr(start, tab == std::string::npos ? std::string::npos : tab - start));
    if (tab == std::string::npos) return cells;
    start = tab + 1;
  }
}

std::vector<std::string> NonEmpty(const std::vector<std::string>& cells) {
  std::vector<std::string> out;
  for (const std::string& c : cells) {
    if (!c.empty()) out.push_back(c);
  }
  return out;
}

TEST(Trc, ReadsOpenSimReferenceFile) {
  const MarkerTrajectories data = ReadTrc(testing::SharedData(kReferenceTrc));
  ASSERT_EQ(data.num_frames(), 73u);
  ASSERT_EQ(data.num_markers(), 31u);
  EXPECT_EQ(data.source_unit(), LengthUnit::kMetre);
  // Times in the file are 0.4, 0.417, 0.433, ... (3 decimals): a constant 60 Hz base.
  ASSERT_TRUE(data.time_base().is_constant());
  EXPECT_EQ(data.time_base().rate_hz(), 60.0);
  EXPECT_EQ(data.time_base().start_time_s(), 0.4);
  EXPECT_NEAR(data.time_base().time_s(72), 1.6, 1e-12);

  const std::vector<std::string> expected_names = {
      "Sternum",       "R.Acromium",    "L.Acromium",    "Top.Head",      "R.ASIS",
      "L.ASIS",        "V.Sacral",      "R.Thigh.Upper", "R.Thigh.Front", "R.Thigh.Rear",
      "R.Shank.Upper", "R.Shank.Front", "R.Shank.Rear",  "R.Heel",        "R.Midfoot.Sup",
      "R.Midfoot.Lat", "R.Toe.Lat",     "R.Toe.Med",     "R.Toe.Tip",     "L.Thigh.Upper",
      "L.Thigh.Front", "L.Thigh.Rear",  "L.Shank.Upper", "L.Shank.Front", "L.Shank.Rear",
      "L.Heel",        "L.Midfoot.Sup", "L.Midfoot.Lat", "L.Toe.Lat",     "L.Toe.Med",
      "L.Toe.Tip"};
  EXPECT_EQ(data.marker_names(), expected_names);

  // Values as printed in the file (metres: no conversion, so exact).
  EXPECT_TRUE(data.valid(0, 0));
  EXPECT_EQ(data.position(0, 0), Eigen::Vector3d(0.67076, 1.3961, -0.025106));
  EXPECT_EQ(data.position(0, 30), Eigen::Vector3d(0.66781, 0.047006, -0.060034));
  EXPECT_EQ(data.position(72, 30), Eigen::Vector3d(0.70121, 0.049148, -0.041512));
  EXPECT_EQ(data.position(1, 0), Eigen::Vector3d(0.66955, 1.3943, -0.025094));
  EXPECT_EQ(data.ValidFraction(), 1.0);
  EXPECT_TRUE(std::isnan(data.residual(0, 0)));
}

TEST(Trc, SerializedHeaderMatchesReferenceAndRowsParseTheSame) {
  const std::string path = testing::SharedData(kReferenceTrc);
  const std::string reference = ReadFileToString(path);
  const MarkerTrajectories data = ParseTrc(reference, path);
  TrcWriteOptions options;
  options.unit = LengthUnit::kMetre;
  options.file_name_in_header = "subject01_synthetic_marker_data.trc";
  const std::string written = SerializeTrc(data, options);

  const std::vector<std::string> ref_lines = SplitLines(reference);
  const std::vector<std::string> our_lines = SplitLines(written);
  ASSERT_EQ(ref_lines.size(), our_lines.size());
  // Lines 1-3 are byte-identical.
  for (int i = 0; i < 3; ++i) EXPECT_EQ(our_lines[i], ref_lines[i]) << "line " << i + 1;
  // Lines 4-5: this reference uses the older "\tname\t" spacing; we write TRCFileAdapter's
  // "name\t\t\t" layout. The labels themselves are the same, in the same order.
  EXPECT_EQ(NonEmpty(SplitTabs(our_lines[3])), NonEmpty(SplitTabs(ref_lines[3])));
  EXPECT_EQ(NonEmpty(SplitTabs(our_lines[4])), NonEmpty(SplitTabs(ref_lines[4])));
  std::string label_line = "Frame#\tTime\t";
  std::string xyz_line = "\t\t";
  for (std::size_t m = 0; m < data.num_markers(); ++m) {
    label_line += data.marker_names()[m] + "\t\t\t";
    const std::string k = std::to_string(m + 1);
    xyz_line += "X" + k + "\tY" + k + "\tZ" + k + "\t";
  }
  EXPECT_EQ(our_lines[3], label_line);
  EXPECT_EQ(our_lines[4], xyz_line);
  EXPECT_EQ(our_lines[5], "");

  // Data rows: the coordinate cells print exactly as in the reference (15 significant digits
  // reproduce these short decimals), except that the reference's one exponent cell uses the
  // Windows three-digit exponent ("-3.81e-006", we write "-3.81e-06"); the time cells carry the
  // exact 60 Hz times where the reference rounded to 3 decimals.
  int exponent_cells = 0;
  for (std::size_t i = 6; i < ref_lines.size(); ++i) {
    const std::vector<std::string> ref_cells = SplitTabs(ref_lines[i]);
    std::vector<std::string> our_cells = SplitTabs(our_lines[i]);
    ASSERT_EQ(our_cells.back(), "");  // OpenSim's trailing tab
    our_cells.pop_back();
    ASSERT_EQ(our_cells.size(), ref_cells.size()) << "line " << i + 1;
    EXPECT_EQ(our_cells[0], ref_cells[0]);
    EXPECT_NEAR(std::stod(our_cells[1]), std::stod(ref_cells[1]), 0.5e-3);
    for (std::size_t c = 2; c < ref_cells.size(); ++c) {
      if (ref_cells[c].find("e-00") != std::string::npos) {
        ++exponent_cells;
        EXPECT_EQ(std::stod(our_cells[c]), std::stod(ref_cells[c]));
        continue;
      }
      EXPECT_EQ(our_cells[c], ref_cells[c]) << "line " << i + 1 << " cell " << c + 1;
    }
  }
  EXPECT_EQ(exponent_cells, 1);
  const MarkerTrajectories again = ParseTrc(written, "written.trc");
  EXPECT_EQ(again.positions(), data.positions());
  EXPECT_EQ(again.time_base().rate_hz(), 60.0);
  EXPECT_EQ(again.time_base().start_time_s(), 0.4);
}

// 15 significant digits: half a unit in the 15th digit is ≤ 5e-15 relative; plus the rounding of
// the unit conversion (≤ 1 ulp, 2.2e-16 relative).
constexpr double kPrintedPrecision = 5e-15 + 2.3e-16;

MarkerTrajectories MakeSample() {
  MarkerTrajectories data(6, {"R.ASIS", "L ASIS", "Heel"}, TimeBase::Constant(100.0, 0.25));
  for (std::size_t f = 0; f < 6; ++f) {
    for (std::size_t m = 0; m < 3; ++m) {
      const double s = static_cast<double>(f * 3 + m);
      data.SetSample(
          f, m,
          Eigen::Vector3d(0.123456789 * s + 0.6172476, -1.0 / (s + 3.0), std::sqrt(2.0) * s - 0.5));
    }
  }
  data.SetMissing(0, 2);  // a trailing marker
  data.SetMissing(3, 0);
  data.SetMissing(3, 1);
  data.SetMissing(5, 1);
  data.set_source_unit(LengthUnit::kMillimetre);
  return data;
}

void ExpectSameSamples(const MarkerTrajectories& a, const MarkerTrajectories& b,
                       double relative_tolerance) {
  ASSERT_EQ(a.num_frames(), b.num_frames());
  ASSERT_EQ(a.num_markers(), b.num_markers());
  EXPECT_EQ(a.marker_names(), b.marker_names());
  for (std::size_t f = 0; f < a.num_frames(); ++f) {
    for (std::size_t m = 0; m < a.num_markers(); ++m) {
      ASSERT_EQ(a.valid(f, m), b.valid(f, m)) << "frame " << f << " marker " << m;
      if (!a.valid(f, m)) continue;
      for (int k = 0; k < 3; ++k) {
        const double x = a.position(f, m)[k];
        EXPECT_NEAR(b.position(f, m)[k], x, relative_tolerance * std::abs(x))
            << "frame " << f << " marker " << m << " axis " << k;
      }
    }
  }
}

TEST(Trc, RoundTripMillimetresWithMissingSamples) {
  const MarkerTrajectories data = MakeSample();
  const std::string text = SerializeTrc(data);  // source unit: mm
  EXPECT_NE(text.find("\n100.000000\t100.000000\t6\t3\tmm\t100.000000\t1\t6\n"), std::string::npos);
  const MarkerTrajectories back = ParseTrc(text, "mm.trc");
  EXPECT_EQ(back.source_unit(), LengthUnit::kMillimetre);
  ExpectSameSamples(data, back, kPrintedPrecision);
  ASSERT_TRUE(back.time_base().is_constant());
  EXPECT_EQ(back.time_base().rate_hz(), 100.0);
  EXPECT_EQ(back.time_base().start_time_s(), 0.25);
  EXPECT_EQ(back.ValidFraction(), data.ValidFraction());
}

TEST(Trc, RoundTripMetresBitExactWith17Digits) {
  const MarkerTrajectories data = MakeSample();
  TrcWriteOptions options;
  options.unit = LengthUnit::kMetre;
  options.significant_digits = 17;
  const MarkerTrajectories back = ParseTrc(SerializeTrc(data, options), "m.trc");
  EXPECT_EQ(back.source_unit(), LengthUnit::kMetre);
  ExpectSameSamples(data, back, 0.0);
}

TEST(Trc, RoundTripCentimetres) {
  const MarkerTrajectories data = MakeSample();
  TrcWriteOptions options;
  options.unit = LengthUnit::kCentimetre;
  const MarkerTrajectories back = ParseTrc(SerializeTrc(data, options), "cm.trc");
  EXPECT_EQ(back.source_unit(), LengthUnit::kCentimetre);
  ExpectSameSamples(data, back, kPrintedPrecision);
}

TEST(Trc, SerializesTheOpenSimLayoutExactly) {
  MarkerTrajectories data(2, {"A", "B"}, TimeBase::Constant(50.0));
  data.SetSample(0, 0, Eigen::Vector3d(1.0, 2.0, -0.0005));
  data.SetSample(1, 1, Eigen::Vector3d(0.001, 0.25, 3.5));
  TrcWriteOptions options;
  options.unit = LengthUnit::kMillimetre;
  options.file_name_in_header = "walk.trc";
  EXPECT_EQ(SerializeTrc(data, options),
            "PathFileType\t4\t(X/Y/Z)\twalk.trc\n"
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
            "OrigDataStartFrame\tOrigNumFrames\n"
            "50.000000\t50.000000\t2\t2\tmm\t50.000000\t1\t2\n"
            "Frame#\tTime\tA\t\t\tB\t\t\t\n"
            "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\t\n"
            "\n"
            "1\t0\t1000\t2000\t-0.5\t\t\t\t\n"
            "2\t0.02\t\t\t\t1\t250\t3500\t\n");
}

TEST(Trc, ExplicitTimesSurviveTheRoundTrip) {
  MarkerTrajectories data(4, {"M"}, TimeBase::Explicit({0.0, 0.01, 0.025, 0.04}));
  for (std::size_t f = 0; f < 4; ++f) data.SetSample(f, 0, Eigen::Vector3d(0.1 * f, 0.2, 0.3));
  const MarkerTrajectories back = ParseTrc(SerializeTrc(data), "explicit.trc");
  ASSERT_FALSE(back.time_base().is_constant());
  EXPECT_EQ(back.time_base().timestamps_s(), data.time_base().timestamps_s());
}

TEST(Trc, ToleratesCommonVariations) {
  // CRLF, no X/Y/Z line, no blank line, trailing tabs, padded cells, "nan" cells, a row that stops
  // after its first marker, old-style label spacing, extra header keys, cm, rounded times.
  const std::string text =
      "PathFileType\t4\t(X/Y/Z)\tv.trc\r\n"
      "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\t"
      "OrigNumFrames\tStartTime\r\n"
      "30\t30\t4\t2\tcm\t30\t1\t4\t0\r\n"
      "Frame#\tTime\t\tA\t\tB\t\r\n"
      "1\t0.000\t1\t2\t3\t4\t5\t6\t\t\r\n"
      "2\t0.033\t 1.5 \t2\t3\r\n"
      "3\t0.067\tnan\tNaN\tnan\t\t\t\r\n"
      "\r\n"
      "4\t0.100\t10\t20\t30\t40\t\t60\r\n"
      "\r\n";
  const MarkerTrajectories data = ParseTrc(text, "v.trc");
  ASSERT_EQ(data.num_frames(), 4u);
  EXPECT_EQ(data.marker_names(), (std::vector<std::string>{"A", "B"}));
  EXPECT_EQ(data.source_unit(), LengthUnit::kCentimetre);
  ASSERT_TRUE(data.time_base().is_constant());
  EXPECT_EQ(data.time_base().rate_hz(), 30.0);
  EXPECT_TRUE(data.valid(0, 1));
  EXPECT_EQ(data.position(0, 1), Eigen::Vector3d(0.04, 0.05, 0.06));
  EXPECT_EQ(data.position(1, 0), Eigen::Vector3d(0.015, 0.02, 0.03));
  EXPECT_FALSE(data.valid(1, 1));  // the row ended after marker A
  EXPECT_FALSE(data.valid(2, 0));
  EXPECT_FALSE(data.valid(2, 1));
  EXPECT_TRUE(data.valid(3, 0));
  EXPECT_FALSE(data.valid(3, 1));  // an empty y cell makes the sample missing
  EXPECT_TRUE(std::isnan(data.position(3, 1).x()));
}

TEST(Trc, ReadsFilesWithoutTheBlankLine) {
  const std::string text =
      "PathFileType\t4\t(X/Y/Z)\tn.trc\n"
      "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\t"
      "OrigNumFrames\n"
      "250\t250\t2\t1\tmm\t250\t1\t2\n"
      "Frame#\tTime\tA\t\t\t\n"
      "\t\tX1\tY1\tZ1\t\n"
      "1\t0.004\t-1.5\t2\t3e3\t\n"
      "2\t0.008\t7\t8\t9";
  const MarkerTrajectories data = ParseTrc(text, "n.trc");
  ASSERT_EQ(data.num_frames(), 2u);
  EXPECT_EQ(data.position(0, 0), Eigen::Vector3d(-0.0015, 0.002, 3.0));
  EXPECT_EQ(data.position(1, 0), Eigen::Vector3d(0.007, 0.008, 0.009));
  ASSERT_TRUE(data.time_base().is_constant());
  EXPECT_EQ(data.time_base().start_time_s(), 0.004);
  EXPECT_EQ(data.time_base().rate_hz(), 250.0);
}

TEST(Trc, IrregularTimesGiveAnExplicitTimeBase) {
  const std::string text =
      "PathFileType\t4\t(X/Y/Z)\tj.trc\n"
      "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\t"
      "OrigNumFrames\n"
      "100\t100\t3\t1\tm\t100\t1\t3\n"
      "Frame#\tTime\tA\t\t\t\n"
      "\t\tX1\tY1\tZ1\t\n"
      "\n"
      "1\t0.00\t1\t2\t3\n"
      "2\t0.01\t1\t2\t3\n"
      "3\t0.05\t1\t2\t3\n";
  const MarkerTrajectories data = ParseTrc(text, "j.trc");
  ASSERT_FALSE(data.time_base().is_constant());
  EXPECT_EQ(data.time_base().timestamps_s(), (std::vector<double>{0.0, 0.01, 0.05}));
}

TEST(Trc, WriteTrcIsAtomicAndNamesTheFile) {
  testing::TempDir dir;
  const std::string path = dir.file("out.trc");
  const MarkerTrajectories data = MakeSample();
  WriteTrc(path, data);
  const std::string text = ReadFileToString(path);
  EXPECT_EQ(text.substr(0, text.find('\n')), "PathFileType\t4\t(X/Y/Z)\tout.trc");
  ExpectSameSamples(data, ReadTrc(path), kPrintedPrecision);
  EXPECT_THROW(WriteTrc(dir.file("missing-folder/out.trc"), data), Error);
  EXPECT_THROW(ReadTrc(dir.file("does-not-exist.trc")), Error);
}

TEST(Trc, WriterRejectsNamesThatCannotBeReadBack) {
  MarkerTrajectories data(1, {"bad\tname"}, TimeBase::Constant(10.0));
  EXPECT_THROW(SerializeTrc(data), Error);
  data.set_marker_name(0, "");
  EXPECT_THROW(SerializeTrc(data), Error);
  data.set_marker_name(0, "ok");
  TrcWriteOptions options;
  options.significant_digits = 18;
  EXPECT_THROW(SerializeTrc(data, options), Error);
}

// A file cut in its last data row (a copy or write that stopped): the row count still matches
// NumFrames, so the cut row must be recognised by the missing line break at the end — a final
// number shorter than its column's others, or missing cells — and is an error at that line.
TEST(Trc, LastRowCutShortIsAnErrorNamingTheLine) {
  MarkerTrajectories data(3, {"A", "B"}, TimeBase::Constant(100.0));
  for (std::size_t f = 0; f < 3; ++f) {
    for (std::size_t m = 0; m < 2; ++m) {
      const double s = 0.1 + 0.0123456789 * static_cast<double>(f + 3 * m + 1);
      data.SetSample(f, m, Eigen::Vector3d(s, -s, s + 0.0471));
    }
  }
  data.set_source_unit(LengthUnit::kMillimetre);
  TrcWriteOptions six;
  six.significant_digits = 6;
  const std::string text = SerializeTrc(data, six);  // rows "…\t<z>\t\n", data on lines 7–9
  ASSERT_EQ(text.substr(text.size() - 2), "\t\n");
  // Complete files without the final line break (or its tab) read as before.
  for (const std::size_t drop : {1, 2}) {
    const MarkerTrajectories back = ParseTrc(text.substr(0, text.size() - drop), "t.trc");
    EXPECT_NEAR(back.position(2, 1).z(), data.position(2, 1).z(), 1e-6);
  }
  auto expect_cut = [&](const std::string& cut, const std::string& what) {
    try {
      ParseTrc(cut, "t.trc");
      ADD_FAILURE() << "accepted a file cut in its last row: ..." << cut.substr(cut.size() - 30);
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
      EXPECT_EQ(e.file(), "t.trc");
      EXPECT_EQ(e.line(), 9) << e.what();
      EXPECT_NE(e.message().find(what), std::string::npos) << e.what();
    }
  };
  // The final number cut mid-way ("198.765" → "198.7").
  const std::size_t last_tab = text.rfind('\t', text.size() - 3);
  const std::string last_number = text.substr(last_tab + 1, text.size() - 3 - last_tab);
  ASSERT_EQ(last_number.size(), 7u) << last_number;
  expect_cut(text.substr(0, text.size() - 4), "final number");
  // Cut inside a marker, and at the boundary after marker A.
  expect_cut(text.substr(0, last_tab), "cut short");
  const std::size_t b_start = text.rfind('\t', text.rfind('\t', last_tab - 1) - 1);
  expect_cut(text.substr(0, b_start), "the last row has 5 of the 8 cells");
}

}  // namespace
}  // namespace kt
