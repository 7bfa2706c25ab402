#include "kinetrace/core/io/c3d.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include "c3d_test_builder.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "test_support.h"

namespace kt {
namespace {

using testing::C3dBuilder;
using testing::MinimalC3d;
using testing::SharedData;

std::string Sample01(const std::string& variant) {
  return SharedData("c3d/c3d_org_sample01/Eb015" + variant + ".c3d");
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Residuals (m) of the measured points: valid with a known residual.
std::vector<double> MeasuredResiduals(const MarkerTrajectories& d, bool labelled_only = false) {
  std::vector<double> out;
  for (std::size_t f = 0; f < d.num_frames(); ++f) {
    for (std::size_t m = 0; m < d.num_markers(); ++m) {
      if (labelled_only && d.marker_names()[m].rfind('*', 0) == 0) continue;
      if (d.valid(f, m) && std::isfinite(d.residual(f, m))) out.push_back(d.residual(f, m));
    }
  }
  return out;
}

bool SameResidual(double a, double b) { return (std::isnan(a) && std::isnan(b)) || a == b; }

// ---------------------------------------------------------------------------------------------
// c3d.org Sample01: one trial stored six ways.

struct Variant {
  const char* name;
  C3dProcessor processor;
  C3dStorage storage;
};
constexpr Variant kVariants[] = {
    {"pi", C3dProcessor::kIntel, C3dStorage::kInt16},
    {"vi", C3dProcessor::kDec, C3dStorage::kInt16},
    {"si", C3dProcessor::kMips, C3dStorage::kInt16},
    {"pr", C3dProcessor::kIntel, C3dStorage::kFloat},
    {"vr", C3dProcessor::kDec, C3dStorage::kFloat},
    {"sr", C3dProcessor::kMips, C3dStorage::kFloat},
};

TEST(C3dSample01, AllSixVariantsHaveTheDocumentedLayout) {
  for (const Variant& v : kVariants) {
    SCOPED_TRACE(v.name);
    const C3dFile f = ReadC3d(Sample01(v.name));
    EXPECT_EQ(f.processor, v.processor);
    EXPECT_EQ(f.storage, v.storage);
    EXPECT_EQ(f.data.num_markers(), 26u);
    EXPECT_EQ(f.data.num_frames(), 450u);
    EXPECT_DOUBLE_EQ(f.data.time_base().rate_hz(), 50.0);
    EXPECT_DOUBLE_EQ(f.data.time_base().start_time_s(), 0.0);
    EXPECT_EQ(f.first_frame, 1);
    EXPECT_EQ(f.last_frame, 450);
    EXPECT_EQ(f.data.source_unit(), LengthUnit::kMillimetre);
    const C3dParameter* labels = f.parameters.Find("POINT", "LABELS");
    ASSERT_NE(labels, nullptr);
    EXPECT_EQ(labels->AsStrings().size(), 48u);  // more labels than POINT:USED
    EXPECT_EQ(f.data.marker_names().front(), "RFT1");
    EXPECT_EQ(f.data.marker_names().back(), "pv4");
    EXPECT_EQ(f.data.analog.num_channels(), 16u);
    EXPECT_DOUBLE_EQ(f.data.analog.rate_hz, 200.0);
    EXPECT_EQ(f.analog_samples_per_frame, 4);
    EXPECT_EQ(f.data.analog.num_samples(), 1800u);
    EXPECT_EQ(f.data.analog.labels.front(), "FX1");
    EXPECT_EQ(f.data.analog.labels.back(), "CH16");
    EXPECT_EQ(f.data.analog.units.front(), "nt");
    EXPECT_NEAR(std::fabs(f.point_scale), 0.0833333, 1e-6);
    ASSERT_EQ(f.header_events.size(), 3u);
    EXPECT_EQ(f.header_events[1].label, "RHS");
    EXPECT_NEAR(f.header_events[1].time_s, 5.4, 1e-6);
    EXPECT_TRUE(f.header_events[1].displayed);
    ASSERT_EQ(f.data.events.size(), 3u);  // no EVENT group: the header events
    EXPECT_EQ(f.data.events[2].label, "RTO");
    EXPECT_NEAR(f.data.events[2].time_s, 7.32, 1e-6);
    // Kept parameters, decoded to host format whatever the processor.
    EXPECT_NEAR(f.parameters.Find("SUBJECT", "WEIGHT")->AsDouble(), 82.7, 1e-5);
    EXPECT_EQ(f.parameters.Find("SUBJECT", "NAME")->AsString(), "elizabeth baumgartner");
    EXPECT_EQ(f.parameters.Find("FORCE_PLATFORM", "CHANNEL")->AsInts().size(), 12u);
    EXPECT_EQ(f.parameters.Find("FORCE_PLATFORM", "CHANNEL")->AsInts()[6], 9);
    EXPECT_EQ(f.parameters.FindGroup("FPLOC")->description, "FP LOC PARAMETERS");
  }
}

TEST(C3dSample01, AllVariantsDecodeToTheSameTrial) {
  const C3dFile ref = ReadC3d(Sample01("pi"));
  for (const Variant& v : kVariants) {
    SCOPED_TRACE(v.name);
    const C3dFile f = ReadC3d(Sample01(v.name));
    ASSERT_EQ(f.data.positions().size(), ref.data.positions().size());
    std::size_t valid = 0;
    for (std::size_t i = 0; i < ref.data.positions().size(); ++i) {
      ASSERT_EQ(f.data.validity()[i], ref.data.validity()[i]) << i;
      if (!ref.data.validity()[i]) continue;
      ++valid;
      ASSERT_TRUE(SameResidual(f.data.residuals()[i], ref.data.residuals()[i])) << i;
      ASSERT_EQ(f.data.camera_masks()[i], ref.data.camera_masks()[i]) << i;
      for (int k = 0; k < 3; ++k) {
        const double a = ref.data.positions()[i][k] / 1e-3;  // mm, int16 × scale
        const double b = f.data.positions()[i][k] / 1e-3;
        if (v.storage == C3dStorage::kInt16) {
          ASSERT_EQ(a, b) << i;
        } else {
          // The float files hold the int16 value rounded to the nearest float: exact equality
          // after rounding, and |diff| ≤ half a float ulp (≤ 1e-4 mm below 2048 mm; the ulp
          // is 2.4e-4 mm between 2048 and 4096 mm, so a flat 1e-4 mm bound cannot hold).
          ASSERT_EQ(static_cast<float>(a), static_cast<float>(b)) << i;
          const double half_ulp = 0.5 * (std::nextafter(static_cast<float>(std::fabs(a)),
                                                        std::numeric_limits<float>::infinity()) -
                                         static_cast<float>(std::fabs(a)));
          ASSERT_LE(std::fabs(a - b), std::max(1e-4, half_ulp)) << i;
        }
      }
    }
    EXPECT_GT(valid, 11000u);
    // Analog: the same raw counts in every variant.
    EXPECT_EQ((f.data.analog.samples - ref.data.analog.samples).cwiseAbs().maxCoeff(), 0.0);
  }
}

TEST(C3dSample01, ResidualWordFollowsFormatsMd) {
  const C3dFile f = ReadC3d(Sample01("pi"));
  const MarkerTrajectories& d = f.data;
  std::size_t measured = 0, single_camera = 0, unknown = 0, masked = 0;
  const double step_m = std::fabs(f.point_scale) * 1e-3;
  for (std::size_t i = 0; i < d.positions().size(); ++i) {
    if (!d.validity()[i]) {
      EXPECT_TRUE(std::isnan(d.positions()[i].x()));
      continue;
    }
    const std::uint64_t mask = d.camera_masks()[i];
    EXPECT_LT(mask, 128u);
    if (mask) ++masked;
    if (!std::isfinite(d.residuals()[i])) {
      ++unknown;
      continue;
    }
    ++measured;
    // Residual = low byte × |scale|: an integer number of steps in 1..255.
    const double steps = d.residuals()[i] / step_m;
    EXPECT_NEAR(steps, std::round(steps), 1e-9);
    EXPECT_GE(std::round(steps), 1.0);
    EXPECT_LE(std::round(steps), 255.0);
    if (mask != 0 && (mask & (mask - 1)) == 0) ++single_camera;
  }
  EXPECT_GT(measured, 11000u);
  EXPECT_EQ(single_camera, 0u);  // with ezc3d's byte swap there would be many
  EXPECT_GT(masked, measured / 2);
  EXPECT_GT(unknown, 0u);  // residual byte 0: valid but not measured
  EXPECT_LT(unknown, 100u);
}

// ---------------------------------------------------------------------------------------------
// Other reference files.

TEST(C3dReference, GaitRawDecInt16) {
  const C3dFile f = ReadC3d(SharedData("c3d/c3d_org_sample03/gait-raw.c3d"));
  EXPECT_EQ(f.processor, C3dProcessor::kDec);
  EXPECT_EQ(f.storage, C3dStorage::kInt16);
  EXPECT_EQ(f.data.num_markers(), 27u);
  EXPECT_EQ(f.data.num_frames(), 142u);
  EXPECT_DOUBLE_EQ(f.data.time_base().rate_hz(), 50.0);
  EXPECT_EQ(f.data.marker_names()[1], "LASI");
  EXPECT_EQ(f.data.marker_descriptions()[1], "Left ASIS");
  EXPECT_EQ(f.data.analog.num_channels(), 30u);
  EXPECT_DOUBLE_EQ(f.data.analog.rate_hz, 800.0);
  EXPECT_EQ(f.data.analog.num_samples(), 142u * 16u);
  const std::vector<double> r = MeasuredResiduals(f.data);
  ASSERT_GT(r.size(), 1000u);
  EXPECT_NEAR(Median(r) * 1e3, 1.17, 0.05);
  // Parameters whose group record comes before (SUBJECTS, group id 7) are attached right.
  EXPECT_EQ(f.parameters.Find("SUBJECTS", "NAMES")->AsStrings().at(0), "A22");
}

TEST(C3dReference, GaitPigModelledPointsHaveUnknownResiduals) {
  const C3dFile f = ReadC3d(SharedData("c3d/c3d_org_sample03/gait-pig.c3d"));
  EXPECT_EQ(f.data.num_markers(), 77u);
  EXPECT_EQ(f.data.marker_names()[0], "A22:RKNE");  // subject prefix kept
  EXPECT_TRUE(f.data.FindMarker("A22:LHipAngles").has_value());
  // Plug-in Gait output: every valid point is modelled, written with residual byte 0.
  EXPECT_GT(f.data.ValidFraction(), 0.5);
  EXPECT_TRUE(MeasuredResiduals(f.data).empty());
  ASSERT_EQ(f.data.events.size(), 9u);  // from the EVENT group
  EXPECT_EQ(f.data.events[0].label, "Foot Strike");
  EXPECT_EQ(f.data.events[0].context, "Left");
  EXPECT_NEAR(f.data.events[0].time_s, 0.57, 1e-5);
}

TEST(C3dReference, ViconZerowirePluginGait) {
  const C3dFile f = ReadC3d(SharedData("c3d/c3d_org_sample32/vicon_zerowire.c3d"));
  EXPECT_EQ(f.processor, C3dProcessor::kIntel);
  EXPECT_EQ(f.storage, C3dStorage::kFloat);
  EXPECT_EQ(f.data.num_frames(), 306u);
  EXPECT_DOUBLE_EQ(f.data.time_base().rate_hz(), 100.0);
  EXPECT_EQ(f.first_frame, 306);  // TRIAL:ACTUAL_START_FIELD
  EXPECT_NEAR(f.data.time_base().start_time_s(), 3.05, 1e-12);
  EXPECT_EQ(f.data.num_markers(), 55u);
  // The full Plug-in Gait marker set: 35 core markers plus the four arm wands.
  const std::set<std::string> pig = {"LASI", "RASI", "LPSI", "RPSI", "LTHI", "LKNE", "LTIB", "LANK",
                                     "LHEE", "LTOE", "RTHI", "RKNE", "RTIB", "RANK", "RHEE", "RTOE",
                                     "LFHD", "RFHD", "LBHD", "RBHD", "C7",   "T10",  "CLAV", "STRN",
                                     "RBAK", "LSHO", "LELB", "LWRA", "LWRB", "LFIN", "RSHO", "RELB",
                                     "RWRA", "RWRB", "RFIN", "LUPA", "RUPA", "LFRM", "RFRM"};
  ASSERT_EQ(pig.size(), 39u);
  std::set<std::string> labelled;
  std::size_t unlabelled = 0;
  for (const std::string& n : f.data.marker_names()) {
    if (n.rfind('*', 0) == 0) {
      ++unlabelled;
    } else {
      labelled.insert(n);
    }
  }
  EXPECT_EQ(labelled, pig);
  EXPECT_EQ(unlabelled, 16u);
  EXPECT_NEAR(Median(MeasuredResiduals(f.data)) * 1e3, 1.04, 0.05);
  EXPECT_NEAR(Median(MeasuredResiduals(f.data, true)) * 1e3, 1.04, 0.006);
  EXPECT_EQ(f.data.analog.num_channels(), 13u);
  EXPECT_DOUBLE_EQ(f.data.analog.rate_hz, 4000.0);
  EXPECT_EQ(f.data.analog.units[3], "Nmm");
  ASSERT_EQ(f.data.events.size(), 10u);
  EXPECT_EQ(f.data.events[1].label, "Foot Off");
  EXPECT_EQ(f.data.events[1].context, "Right");
  EXPECT_NEAR(f.data.events[1].time_s, 3.5, 1e-6);
  EXPECT_EQ(f.parameters.Find("manufacturer", "company")->AsString(), "Vicon");
}

// ---------------------------------------------------------------------------------------------
// Parameters API.

TEST(C3dParameters, CaseInsensitiveLookupAndReplace) {
  const C3dFile f = ReadC3d(Sample01("pi"));
  const C3dParameter* a = f.parameters.Find("POINT", "RATE");
  ASSERT_NE(a, nullptr);
  EXPECT_EQ(f.parameters.Find("point", "Rate"), a);
  EXPECT_DOUBLE_EQ(a->AsDouble(), 50.0);
  EXPECT_EQ(f.parameters.Find("POINT", "NOPE"), nullptr);
  EXPECT_EQ(f.parameters.Find("NOPE", "RATE"), nullptr);
  EXPECT_NE(f.parameters.FindGroup("force_platform"), nullptr);

  C3dParameters p;
  p.Set(C3dParameter::Int16("Grp", "A", 3));
  p.Set(C3dParameter::Float("GRP", "B", 2.5f));
  p.Set(C3dParameter::Int16("grp", "a", -7));  // replaces in place
  ASSERT_EQ(p.parameters().size(), 2u);
  ASSERT_EQ(p.groups().size(), 1u);
  EXPECT_EQ(p.parameters()[0].AsInt(), -7);
  EXPECT_EQ(p.parameters()[1].name(), "B");
  EXPECT_TRUE(p.Remove("GRP", "A"));
  EXPECT_FALSE(p.Remove("GRP", "A"));
  EXPECT_EQ(p.Find("grp", "b")->AsDouble(), 2.5);
}

TEST(C3dParameters, TypedAccessAndStrings) {
  const C3dParameter s = C3dParameter::Strings("G", "L", {"AB", "", "CDEF"}, 4);
  EXPECT_EQ(s.dims(), (std::vector<int>{4, 3}));
  EXPECT_EQ(s.AsStrings(), (std::vector<std::string>{"AB", "", "CDEF"}));
  EXPECT_THROW(s.AsInts(), Error);
  EXPECT_EQ(C3dParameter::String("G", "U", "mm  ").AsString(), "mm");
  const C3dParameter i = C3dParameter::Int16s("G", "F", {-1, 2});
  EXPECT_EQ(i.AsInts(), (std::vector<int>{-1, 2}));
  EXPECT_EQ(i.AsUint16s(), (std::vector<int>{65535, 2}));
  EXPECT_THROW(i.AsStrings(), Error);
  EXPECT_EQ(C3dParameter::Float("G", "X", 2.6f).AsInt(), 3);
  EXPECT_THROW(C3dParameter::Strings("G", "L", {std::string(300, 'x')}), Error);
  EXPECT_THROW(C3dParameter("G", "X", C3dType::kInt16, {2}, {1, 2, 3}), Error);
}

// ---------------------------------------------------------------------------------------------
// Hand-built files: reader rules checked against an independent encoder.

TEST(C3dRead, ResidualWordRules) {
  for (C3dProcessor proc : {C3dProcessor::kIntel, C3dProcessor::kDec, C3dProcessor::kMips}) {
    for (float scale : {0.5f, -0.25f}) {
      SCOPED_TRACE(std::string(ToString(proc)) + " scale " + std::to_string(scale));
      C3dBuilder b(proc);
      const int points = 6;
      b.Word(2, points);
      b.Word(4, 11);
      b.Word(5, 11);
      b.HeaderFloat(7, scale);
      b.HeaderFloat(11, 25.0f);  // POINT:RATE absent: header words 11-12
      b.Group(1, "POINT");
      b.Int16s(1, "USED", {points});
      b.String(1, "UNITS", "mm  ");
      const bool fl = scale < 0;
      // W4: 0x0305 → mask 3, residual 5 steps; 0x0300 → valid, residual unknown; −1 invalid;
      // bit 15 set (65535 as a float) invalid; 0x7F01 → mask 127; float NaN / 1e6 invalid.
      const float nan = std::numeric_limits<float>::quiet_NaN();
      const std::vector<float> w4 = {0x0305, 0x0300,       -1, fl ? 65535.0f : -32768.0f,
                                     0x7F01, fl ? nan : -2};
      for (int m = 0; m < points; ++m) {
        for (float c : {10.0f + m, -4.0f, 2.0f}) {
          if (fl) {
            b.DataF32(c);
          } else {
            b.DataI16(static_cast<int>(c));
          }
        }
        if (fl) {
          b.DataF32(w4[static_cast<std::size_t>(m)]);
        } else {
          b.DataI16(static_cast<int>(w4[static_cast<std::size_t>(m)]));
        }
      }
      const C3dFile f = ParseC3d(b.Build(), "rules.c3d");
      EXPECT_EQ(f.processor, proc);
      const MarkerTrajectories& d = f.data;
      ASSERT_EQ(d.num_frames(), 1u);
      ASSERT_EQ(d.num_markers(), 6u);
      EXPECT_DOUBLE_EQ(d.time_base().rate_hz(), 25.0);
      EXPECT_DOUBLE_EQ(d.time_base().start_time_s(), 10.0 / 25.0);
      const double unit = (fl ? 1.0 : scale) * 1e-3;  // metres per stored step
      EXPECT_TRUE(d.valid(0, 0));
      EXPECT_NEAR(d.position(0, 0).x(), 10.0 * unit, 1e-12);
      EXPECT_NEAR(d.position(0, 0).y(), -4.0 * unit, 1e-12);
      EXPECT_EQ(d.camera_mask(0, 0), 3u);
      EXPECT_NEAR(d.residual(0, 0), 5 * std::fabs(scale) * 1e-3, 1e-12);
      EXPECT_TRUE(d.valid(0, 1));
      EXPECT_TRUE(std::isnan(d.residual(0, 1)));
      EXPECT_EQ(d.camera_mask(0, 1), 3u);
      EXPECT_FALSE(d.valid(0, 2));
      EXPECT_TRUE(std::isnan(d.position(0, 2).x()));
      EXPECT_FALSE(d.valid(0, 3));
      EXPECT_TRUE(d.valid(0, 4));
      EXPECT_EQ(d.camera_mask(0, 4), 127u);
      EXPECT_FALSE(d.valid(0, 5));
    }
  }
}

TEST(C3dRead, DecFloatKnownBytes) {
  // DEC F-float 50.0 is 0x43480000 as sign/exponent/fraction (IEEE 0x42480000 with the
  // exponent bias 128), stored as the 16-bit words 0x4348, 0x0000, each little-endian.
  C3dBuilder b(C3dProcessor::kDec);
  b.Word(2, 1);
  b.Word(4, 1);
  b.Word(5, 1);
  b.HeaderFloat(7, -1.0f);
  b.Group(1, "POINT");
  b.Int16s(1, "USED", {1});
  b.Floats(1, "RATE", {1.0f});  // overwritten below with literal bytes
  for (int k = 0; k < 4; ++k) b.DataF32(0.0f);
  std::string bytes = b.Build();
  const std::string rate_bytes("\x48\x43\x00\x00", 4);
  const std::size_t pos = bytes.find("RATE") + 4 + 2 + 2;  // name, offset, type+ndims
  std::memcpy(&bytes[pos], rate_bytes.data(), 4);
  const C3dFile f = ParseC3d(bytes, "dec.c3d");
  EXPECT_EQ(f.data.time_base().rate_hz(), 50.0);
  // Zero W4 in a float file: valid, residual unknown.
  EXPECT_TRUE(f.data.valid(0, 0));
  EXPECT_TRUE(std::isnan(f.data.residual(0, 0)));
}

TEST(C3dRead, GroupsAfterParametersLockedFlagsAndQuirks) {
  C3dBuilder b;
  b.Word(2, 3);
  b.Word(4, 1);
  b.Word(5, 2);
  b.HeaderFloat(7, 1.0f);
  b.HeaderFloat(11, 60.0f);
  // Parameters first, their group records last.
  b.Int16s(1, "USED", {3});
  b.Floats(1, "RATE", {120.0f});
  b.LockLast();
  b.Describe("frame rate");
  b.String(1, "UNITS", "cm");
  // More labels than USED, with a duplicate.
  b.Strings(1, "LABELS", {"A", "B", "A", "EXTRA"}, 6);
  b.Strings(1, "DESCRIPTIONS", {"first"}, 8);
  b.Strings(5, "NOTE", {"hello"}, 5);
  b.Group(5, "CUSTOM", "a custom group", true);
  b.Group(1, "point", "points");
  for (int k = 0; k < 2 * 3; ++k) {
    b.DataI16(k);
    b.DataI16(0);
    b.DataI16(0);
    b.DataI16(1);
  }
  const C3dFile f = ParseC3d(b.Build(), "quirks.c3d");
  EXPECT_EQ(f.data.marker_names(), (std::vector<std::string>{"A", "B", "A"}));
  EXPECT_EQ(f.data.marker_descriptions(), (std::vector<std::string>{"first", "", ""}));
  EXPECT_DOUBLE_EQ(f.data.time_base().rate_hz(), 120.0);  // parameter beats header
  EXPECT_EQ(f.data.source_unit(), LengthUnit::kCentimetre);
  EXPECT_NEAR(f.data.position(1, 2).x(), 5 * 0.01, 1e-15);
  const C3dParameter* rate = f.parameters.Find("POINT", "RATE");
  ASSERT_NE(rate, nullptr);
  EXPECT_TRUE(rate->locked());
  EXPECT_EQ(rate->description(), "frame rate");
  EXPECT_EQ(rate->group(), "point");
  ASSERT_NE(f.parameters.FindGroup("custom"), nullptr);
  EXPECT_TRUE(f.parameters.FindGroup("custom")->locked);
  EXPECT_EQ(f.parameters.FindGroup("POINT")->description, "points");
  EXPECT_EQ(f.parameters.Find("CUSTOM", "NOTE")->AsString(), "hello");
  // Residual byte 1 × scale 1 cm.
  EXPECT_NEAR(f.data.residual(0, 0), 0.01, 1e-15);
}

TEST(C3dRead, UnitsVariants) {
  for (const auto& [text, metres] : std::vector<std::pair<std::string, double>>{
           {"mm", 1e-3}, {"mm  ", 1e-3}, {"m", 1.0}, {"cm", 1e-2}, {"", 1e-3}}) {
    C3dBuilder b = MinimalC3d(1, 1, -1.0f);
    b.String(1, "UNITS", text);  // a second UNITS record replaces the first
    const C3dFile f = ParseC3d(b.Build(), "u.c3d");
    EXPECT_DOUBLE_EQ(f.data.position(0, 0).z(), metres) << "'" << text << "'";
  }
}

TEST(C3dRead, AnalogUnsignedOffsetScales) {
  C3dBuilder b;
  b.Word(2, 1);
  b.Word(3, 4);  // 2 channels × 2 samples per frame
  b.Word(4, 1);
  b.Word(5, 1);
  b.Word(10, 2);
  b.HeaderFloat(7, 1.0f);
  b.HeaderFloat(11, 100.0f);
  b.Group(1, "POINT");
  b.Int16s(1, "USED", {1});
  b.Group(2, "ANALOG");
  b.Int16s(2, "USED", {2});
  b.Strings(2, "LABELS", {"EMG", "FZ"}, 4);
  b.Strings(2, "UNITS", {"V", "N"}, 2);
  b.Floats(2, "SCALE", {0.5f, 2.0f});
  b.Int16s(2, "OFFSET", {static_cast<std::int16_t>(32768), 10});  // 32768 as uint16
  b.Floats(2, "GEN_SCALE", {2.0f});
  b.String(2, "FORMAT", "UNSIGNED");
  b.Floats(2, "RATE", {200.0f});
  for (int v : {1, 2, 3, 4}) b.DataI16(v);
  for (int v : {40000, 12, 32768, 9}) b.DataI16(v);  // sample-major: s0 c0, s0 c1, s1 c0, ...
  const C3dFile f = ParseC3d(b.Build(), "a.c3d");
  const AnalogChannels& a = f.data.analog;
  ASSERT_EQ(a.num_channels(), 2u);
  ASSERT_EQ(a.num_samples(), 2u);
  EXPECT_DOUBLE_EQ(a.rate_hz, 200.0);
  EXPECT_EQ(a.units, (std::vector<std::string>{"V", "N"}));
  EXPECT_DOUBLE_EQ(a.samples(0, 0), (40000 - 32768) * 0.5 * 2.0);
  EXPECT_DOUBLE_EQ(a.samples(0, 1), (12 - 10) * 2.0 * 2.0);
  EXPECT_DOUBLE_EQ(a.samples(1, 0), 0.0);
  EXPECT_DOUBLE_EQ(a.samples(1, 1), (9 - 10) * 2.0 * 2.0);
}

TEST(C3dRead, LongFramesViaTrialFieldsAndHeaderRange) {
  const int frames = 70000;
  // POINT:FRAMES = 65535 and no LONG_FRAMES: TRIAL:ACTUAL_START/END_FIELD (low word first).
  C3dBuilder b;
  b.Word(2, 1);
  b.Word(4, 1);
  b.Word(5, 65535);
  b.HeaderFloat(7, 1.0f);
  b.HeaderFloat(11, 1000.0f);
  b.Group(1, "POINT");
  b.Int16s(1, "USED", {1});
  b.Int16s(1, "FRAMES", {-1});  // 0xFFFF
  b.Group(2, "TRIAL");
  const int start = 5;
  const int end = start + frames - 1;
  b.Int16s(2, "ACTUAL_START_FIELD", {start, 0});
  b.Int16s(2, "ACTUAL_END_FIELD", {static_cast<std::int16_t>(end & 0xFFFF), end >> 16});
  for (int f = 0; f < frames; ++f) {
    b.DataI16(f % 30000);
    b.DataI16(0);
    b.DataI16(0);
    b.DataI16(0);
  }
  const C3dFile f = ParseC3d(b.Build(), "long.c3d");
  ASSERT_EQ(f.data.num_frames(), static_cast<std::size_t>(frames));
  EXPECT_EQ(f.first_frame, start);
  EXPECT_EQ(f.last_frame, end);
  EXPECT_DOUBLE_EQ(f.data.time_base().start_time_s(), (start - 1) / 1000.0);
  EXPECT_DOUBLE_EQ(f.data.position(69999, 0).x(), (69999 % 30000) * 1e-3);

  // No POINT:FRAMES and no TRIAL fields: header last − first + 1.
  C3dBuilder h;
  h.Word(2, 1);
  h.Word(4, 7);
  h.Word(5, 9);
  h.HeaderFloat(7, -1.0f);
  h.HeaderFloat(11, 10.0f);
  h.Group(1, "POINT");
  h.Int16s(1, "USED", {1});
  for (int k = 0; k < 3 * 4; ++k) h.DataF32(static_cast<float>(k));
  const C3dFile g = ParseC3d(h.Build(), "h.c3d");
  EXPECT_EQ(g.data.num_frames(), 3u);
  EXPECT_EQ(g.first_frame, 7);
  EXPECT_DOUBLE_EQ(g.data.time_base().start_time_s(), 0.6);
  EXPECT_DOUBLE_EQ(g.data.position(2, 0).z(), 10e-3);
}

// ---------------------------------------------------------------------------------------------
// Writer: bytes per formats.md, then round trips.

MarkerTrajectories SmallTrial() {
  MarkerTrajectories d(4, {"LASI", "RASI", "LASI"}, TimeBase::Constant(100.0, 0.25));
  d.set_source_unit(LengthUnit::kMillimetre);
  d.set_marker_description(1, "right asis");
  for (std::size_t f = 0; f < 4; ++f) {
    for (std::size_t m = 0; m < 3; ++m) {
      const Eigen::Vector3d x(0.1 * f + 0.01 * m, -0.5 + 0.001 * f, 1.25 - 0.3 * m);
      d.SetSample(f, m, x, (0.5 + 0.25 * static_cast<double>(f)) * 1e-3, 0x5u + m);
    }
  }
  d.SetMissing(2, 1);
  d.SetSample(3, 2, Eigen::Vector3d(0.2, 0.3, 0.4));  // residual unknown, mask unknown
  d.analog.rate_hz = 200.0;
  d.analog.labels = {"FZ", "EMG1"};
  d.analog.units = {"N", "V"};
  d.analog.descriptions = {"vertical force", ""};
  d.analog.samples.resize(8, 2);
  for (int i = 0; i < 8; ++i) {
    d.analog.samples(i, 0) = 100.0 * i - 300.0;
    d.analog.samples(i, 1) = 0.001 * i;
  }
  d.events = {{"Foot Strike", "Left", 0.26}, {"Foot Off", "Right", 0.27}};
  return d;
}

TEST(C3dWrite, ResidualWordBytesMatchFormatsMd) {
  const MarkerTrajectories d = SmallTrial();
  for (C3dStorage storage : {C3dStorage::kInt16, C3dStorage::kFloat}) {
    C3dWriteOptions o;
    o.storage = storage;
    const std::string bytes = SerializeC3d(d, o);
    ASSERT_EQ(bytes.size() % 512, 0u);
    const auto* u = reinterpret_cast<const std::uint8_t*>(bytes.data());
    ASSERT_EQ(u[1], 0x50);
    const std::size_t param = (u[0] - 1) * 512;
    EXPECT_EQ(u[param + 3], 84);  // Intel
    const int data_start = u[16] | u[17] << 8;
    float scale;
    std::memcpy(&scale, u + 12, 4);
    const std::size_t esize = storage == C3dStorage::kFloat ? 4 : 2;
    EXPECT_EQ(scale < 0, storage == C3dStorage::kFloat);
    const std::size_t frame_bytes = (3 * 4 + 2 * 2) * esize;
    const auto w4 = [&](std::size_t f, std::size_t m) -> double {
      const std::uint8_t* p = u + (data_start - 1) * 512 + f * frame_bytes + m * 4 * esize;
      if (esize == 4) {
        float v;
        std::memcpy(&v, p + 12, 4);
        return v;
      }
      return static_cast<std::int16_t>(p[6] | p[7] << 8);
    };
    const double step_mm = std::fabs(scale);
    if (storage == C3dStorage::kFloat) {
      // Residuals 0.5..1.25 mm → |scale| = 0.005 mm (1.25 / 255 rounded up to 1-2-5).
      EXPECT_FLOAT_EQ(step_mm, 0.005f);
    }
    // Frame 1 marker 0: mask 5, residual 0.75 mm.
    EXPECT_EQ(w4(1, 0), (5 << 8) | std::lround(0.75 / step_mm));
    EXPECT_EQ(w4(1, 2), (7 << 8) | std::lround(0.75 / step_mm));
    EXPECT_EQ(w4(2, 1), -1.0);  // invalid
    EXPECT_EQ(w4(3, 2), 0.0);   // valid, residual and mask unknown
  }
}

void ExpectSameTrajectories(const MarkerTrajectories& a, const MarkerTrajectories& b,
                            double position_tol_m, double residual_tol_m) {
  ASSERT_EQ(a.num_frames(), b.num_frames());
  ASSERT_EQ(a.marker_names(), b.marker_names());
  EXPECT_EQ(a.marker_descriptions(), b.marker_descriptions());
  EXPECT_DOUBLE_EQ(a.time_base().rate_hz(), b.time_base().rate_hz());
  EXPECT_NEAR(a.time_base().start_time_s(), b.time_base().start_time_s(), 1e-9);
  for (std::size_t i = 0; i < a.positions().size(); ++i) {
    ASSERT_EQ(a.validity()[i], b.validity()[i]) << i;
    if (!a.validity()[i]) continue;
    ASSERT_EQ(a.camera_masks()[i] & 0x7F, b.camera_masks()[i]) << i;
    ASSERT_EQ(std::isfinite(a.residuals()[i]), std::isfinite(b.residuals()[i])) << i;
    if (std::isfinite(a.residuals()[i])) {
      ASSERT_NEAR(a.residuals()[i], b.residuals()[i], residual_tol_m) << i;
    }
    for (int k = 0; k < 3; ++k) {
      const double x = a.positions()[i][k];
      ASSERT_NEAR(x, b.positions()[i][k], position_tol_m + 1e-9 * std::fabs(x)) << i;
    }
  }
}

TEST(C3dWrite, RoundTripViconFloatIsExact) {
  const C3dFile in = ReadC3d(SharedData("c3d/c3d_org_sample32/vicon_zerowire.c3d"));
  C3dParameters keep = in.parameters;
  keep.AddGroup("KINETRACE", "custom group");
  keep.Set(C3dParameter::Strings("KINETRACE", "NOTES", {"survives", "round trip"}));
  keep.Set(C3dParameter::Floats("kinetrace", "VALUES", {1.5f, -2.25f}));
  for (C3dProcessor proc : {C3dProcessor::kIntel, C3dProcessor::kDec, C3dProcessor::kMips}) {
    SCOPED_TRACE(std::string(ToString(proc)));
    C3dWriteOptions o;
    o.processor = proc;
    const C3dFile out = ParseC3d(SerializeC3d(in.data, o, &keep), "rt.c3d");
    EXPECT_EQ(out.processor, proc);
    EXPECT_EQ(out.storage, C3dStorage::kFloat);
    EXPECT_EQ(out.data.source_unit(), LengthUnit::kMillimetre);
    EXPECT_EQ(out.first_frame, 306);
    // Residual bytes × 0.01 mm read; rewritten with |scale| = 0.01 mm again: exact.
    EXPECT_NEAR(out.point_scale, -0.01, 1e-9);
    ExpectSameTrajectories(in.data, out.data, 0.0, 1e-12);
    EXPECT_EQ(out.data.analog.labels, in.data.analog.labels);
    EXPECT_EQ(out.data.analog.units, in.data.analog.units);
    EXPECT_EQ(out.data.analog.descriptions, in.data.analog.descriptions);
    EXPECT_DOUBLE_EQ(out.data.analog.rate_hz, 4000.0);
    EXPECT_EQ((out.data.analog.samples - in.data.analog.samples).cwiseAbs().maxCoeff(), 0.0);
    ASSERT_EQ(out.data.events.size(), in.data.events.size());
    for (std::size_t e = 0; e < in.data.events.size(); ++e) {
      EXPECT_EQ(out.data.events[e].label, in.data.events[e].label);
      EXPECT_EQ(out.data.events[e].context, in.data.events[e].context);
      EXPECT_NEAR(out.data.events[e].time_s, in.data.events[e].time_s, 1e-6);
    }
    ASSERT_EQ(out.header_events.size(), 10u);
    EXPECT_EQ(out.header_events[0].label, "Foot");
    // Kept parameters, including the custom group.
    EXPECT_EQ(out.parameters.Find("KINETRACE", "NOTES")->AsStrings(),
              (std::vector<std::string>{"survives", "round trip"}));
    EXPECT_EQ(out.parameters.Find("KINETRACE", "VALUES")->AsDoubles(),
              (std::vector<double>{1.5, -2.25}));
    EXPECT_EQ(out.parameters.FindGroup("KINETRACE")->description, "custom group");
    EXPECT_DOUBLE_EQ(out.parameters.Find("PROCESSING", "Bodymass")->AsDouble(), 54.5);
    EXPECT_EQ(out.parameters.Find("SUBJECTS", "NAMES")->AsString(), "Scott Drummond");
    EXPECT_EQ(out.parameters.Find("EVENT", "ICON_IDS")->AsInts(),
              in.parameters.Find("EVENT", "ICON_IDS")->AsInts());
    EXPECT_EQ(out.parameters.Find("EMG", "TYPE")->AsInts(),
              in.parameters.Find("EMG", "TYPE")->AsInts());
    // Every kept parameter is present with the same data, except those the writer owns.
    const std::set<std::string> owned = {"POINT:DATA_START",   "POINT:SCALE", "POINT:LABELS",
                                         "POINT:DESCRIPTIONS", "POINT:UNITS", "POINT:FRAMES",
                                         "POINT:RATE",         "POINT:USED"};
    for (const C3dParameter& p : keep.parameters()) {
      const C3dParameter* q = out.parameters.Find(p.group(), p.name());
      ASSERT_NE(q, nullptr) << p.group() << ":" << p.name();
      if (p.group() == "ANALOG" || p.group() == "TRIAL" || p.group() == "EVENT" ||
          owned.count(p.group() + ":" + p.name())) {
        continue;
      }
      EXPECT_EQ(q->data(), p.data()) << p.group() << ":" << p.name();
      EXPECT_EQ(q->dims(), p.dims()) << p.group() << ":" << p.name();
    }
  }
}

TEST(C3dWrite, RoundTripEveryProcessorAndStorage) {
  const MarkerTrajectories d = SmallTrial();
  for (C3dProcessor proc : {C3dProcessor::kIntel, C3dProcessor::kDec, C3dProcessor::kMips}) {
    for (C3dStorage storage : {C3dStorage::kFloat, C3dStorage::kInt16}) {
      SCOPED_TRACE(std::string(ToString(proc)) + " " + std::string(ToString(storage)));
      C3dWriteOptions o;
      o.processor = proc;
      o.storage = storage;
      testing::TempDir dir;
      const std::string path = dir.file("t.c3d");
      WriteC3d(path, d, o);
      const C3dFile f = ReadC3d(path);
      EXPECT_EQ(f.processor, proc);
      EXPECT_EQ(f.storage, storage);
      EXPECT_EQ(f.first_frame, 26);  // 0.25 s × 100 Hz + 1
      const double step_m = std::fabs(f.point_scale) * 1e-3;
      if (storage == C3dStorage::kFloat) {
        // Floats: positions to float precision (mm values ≤ 1250), residuals to the step.
        ExpectSameTrajectories(d, f.data, 1250e-3 * 6e-8, step_m / 2 + 1e-15);
      } else {
        // POINT:SCALE = max |coordinate| / 32000 = 1250 mm / 32000.
        EXPECT_NEAR(f.point_scale, 1250.0 / 32000.0, 1e-6);
        ExpectSameTrajectories(d, f.data, step_m / 2 + 1e-12, step_m / 2 + 1e-12);
      }
      const AnalogChannels& a = f.data.analog;
      EXPECT_EQ(a.labels, d.analog.labels);
      EXPECT_EQ(a.units, d.analog.units);
      EXPECT_EQ(a.descriptions, d.analog.descriptions);
      EXPECT_DOUBLE_EQ(a.rate_hz, 200.0);
      ASSERT_EQ(a.num_samples(), 8u);
      for (Eigen::Index c = 0; c < 2; ++c) {
        const double full = d.analog.samples.col(c).cwiseAbs().maxCoeff();
        const double tol = storage == C3dStorage::kFloat ? full * 1e-7 : full / 32000.0 / 2;
        for (Eigen::Index i = 0; i < 8; ++i) {
          EXPECT_NEAR(a.samples(i, c), d.analog.samples(i, c), tol * 1.0001);
        }
      }
      ASSERT_EQ(f.data.events.size(), 2u);
      EXPECT_EQ(f.data.events[0].label, "Foot Strike");
      EXPECT_EQ(f.data.events[1].context, "Right");
      EXPECT_NEAR(f.data.events[1].time_s, 0.27, 1e-7);
      ASSERT_EQ(f.header_events.size(), 2u);
      EXPECT_EQ(f.header_events[1].label, "Foot");
      EXPECT_NEAR(f.header_events[1].time_s, 0.27, 1e-7);
    }
  }
}

TEST(C3dWrite, RoundTripSample01Int16ToMetres) {
  const C3dFile in = ReadC3d(Sample01("vi"));
  C3dWriteOptions o;
  o.storage = C3dStorage::kInt16;
  o.unit = LengthUnit::kMetre;
  const C3dFile out = ParseC3d(SerializeC3d(in.data, o, &in.parameters), "m.c3d");
  EXPECT_EQ(out.data.source_unit(), LengthUnit::kMetre);
  EXPECT_EQ(out.parameters.Find("POINT", "UNITS")->AsString(), "m");
  const double step_m = out.point_scale;  // metres per step
  EXPECT_GT(step_m, 0.0);
  // Residuals up to 255 × 0.083 mm = 21 mm fit only partly in 255 × step (≈ 0.1 mm steps):
  // larger ones clamp to 255 × step, smaller ones round to the step.
  const MarkerTrajectories& a = in.data;
  const MarkerTrajectories& b = out.data;
  ASSERT_EQ(a.positions().size(), b.positions().size());
  for (std::size_t i = 0; i < a.positions().size(); ++i) {
    ASSERT_EQ(a.validity()[i], b.validity()[i]);
    if (!a.validity()[i]) continue;
    ASSERT_LE((a.positions()[i] - b.positions()[i]).cwiseAbs().maxCoeff(), step_m / 2 + 1e-12);
    ASSERT_EQ(a.camera_masks()[i], b.camera_masks()[i]);
    if (std::isfinite(a.residuals()[i])) {
      const double expected = std::min(a.residuals()[i], 255 * step_m);
      ASSERT_NEAR(b.residuals()[i], expected, step_m / 2 + 1e-12);
    } else {
      ASSERT_TRUE(std::isnan(b.residuals()[i]));
    }
  }
  // Stale ANALOG:LABELS entries (32 labels for 16 channels) are replaced.
  EXPECT_EQ(out.parameters.Find("ANALOG", "LABELS")->AsStrings().size(), 16u);
  EXPECT_EQ(out.parameters.Find("FORCE_PLATFORM", "CHANNEL")->AsInts(),
            in.parameters.Find("FORCE_PLATFORM", "CHANNEL")->AsInts());
  EXPECT_LE((out.data.analog.samples - in.data.analog.samples).cwiseAbs().maxCoeff(),
            in.data.analog.samples.cwiseAbs().maxCoeff() / 32000.0);
}

TEST(C3dWrite, ManyPointsUseLabels2) {
  const std::size_t n = 300;
  std::vector<std::string> names;
  for (std::size_t m = 0; m < n; ++m) names.push_back(std::string("M").append(std::to_string(m)));
  MarkerTrajectories d(2, names, TimeBase::Constant(30.0));
  for (std::size_t m = 0; m < n; ++m) {
    d.SetSample(0, m, Eigen::Vector3d(0.001 * static_cast<double>(m), 0, 0), 1e-3, 3);
  }
  const C3dFile f = ParseC3d(SerializeC3d(d), "many.c3d");
  EXPECT_EQ(f.data.marker_names(), names);
  ASSERT_NE(f.parameters.Find("POINT", "LABELS2"), nullptr);
  EXPECT_EQ(f.parameters.Find("POINT", "LABELS")->AsStrings().size(), 255u);
  EXPECT_EQ(f.parameters.Find("POINT", "LABELS2")->AsStrings().size(), 45u);
  EXPECT_NEAR(f.data.position(0, 299).x(), 0.299, 0.299 * 6e-8);  // float, metres
  EXPECT_FALSE(f.data.valid(1, 299));
  // Writing fewer points with those parameters kept drops the stale LABELS2.
  MarkerTrajectories few(1, {"A"}, TimeBase::Constant(30.0));
  const C3dFile g = ParseC3d(SerializeC3d(few, {}, &f.parameters), "few.c3d");
  EXPECT_EQ(g.parameters.Find("POINT", "LABELS2"), nullptr);
  EXPECT_EQ(g.data.marker_names(), (std::vector<std::string>{"A"}));
}

TEST(C3dWrite, MoreThan65535FramesUseLongFrames) {
  const std::size_t frames = 70001;
  MarkerTrajectories d(frames, {"X"}, TimeBase::Constant(1000.0));
  for (std::size_t f = 0; f < frames; f += 7) {
    d.SetSample(f, 0, Eigen::Vector3d(1e-6 * static_cast<double>(f), 0.0, 1.0));
  }
  C3dWriteOptions o;
  o.storage = C3dStorage::kInt16;
  const C3dFile f = ParseC3d(SerializeC3d(d, o), "long.c3d");
  ASSERT_EQ(f.data.num_frames(), frames);
  EXPECT_EQ(f.parameters.Find("POINT", "FRAMES")->AsUint16s().at(0), 65535);
  EXPECT_DOUBLE_EQ(f.parameters.Find("POINT", "LONG_FRAMES")->AsDouble(), 70001.0);
  EXPECT_EQ(f.last_frame, 70001);
  EXPECT_TRUE(f.data.valid(70000, 0));
  EXPECT_FALSE(f.data.valid(69999, 0));
  EXPECT_NEAR(f.data.position(70000, 0).x(), 0.070000, f.point_scale * 1e-3);
}

TEST(C3dWrite, RejectsWhatC3dCannotHold) {
  MarkerTrajectories empty(0, {"A"}, TimeBase::Constant(10.0));
  EXPECT_THROW(SerializeC3d(empty), Error);
  MarkerTrajectories explicit_time(2, {"A"}, TimeBase::Explicit({0.0, 0.3}));
  EXPECT_THROW(SerializeC3d(explicit_time), Error);
  MarkerTrajectories bad_analog(2, {"A"}, TimeBase::Constant(10.0));
  bad_analog.analog.rate_hz = 15.0;  // not a multiple of 10 Hz
  bad_analog.analog.labels = {"C"};
  bad_analog.analog.samples = Eigen::MatrixXd::Zero(3, 1);
  EXPECT_THROW(SerializeC3d(bad_analog), Error);
  bad_analog.analog.rate_hz = 20.0;  // 4 samples needed, 3 given
  EXPECT_THROW(SerializeC3d(bad_analog), Error);
  MarkerTrajectories dec_range(1, {"A"}, TimeBase::Constant(10.0));
  dec_range.SetSample(0, 0, Eigen::Vector3d(1e38, 0, 0));
  C3dWriteOptions o;
  o.processor = C3dProcessor::kDec;
  o.unit = LengthUnit::kMillimetre;
  EXPECT_THROW(SerializeC3d(dec_range, o), Error);
  dec_range.SetSample(0, 0, Eigen::Vector3d(1e-45, 0, 0));  // an IEEE subnormal in mm
  EXPECT_THROW(SerializeC3d(dec_range, o), Error);
  MarkerTrajectories huge(1, {"A"}, TimeBase::Constant(10.0));
  huge.SetSample(0, 0, Eigen::Vector3d(1e37, 0, 0));  // 1e40 mm: beyond float
  o.processor = C3dProcessor::kIntel;
  EXPECT_THROW(SerializeC3d(huge, o), Error);
  o.storage = C3dStorage::kInt16;
  EXPECT_THROW(SerializeC3d(huge, o), Error);
  // A failed write leaves no file behind.
  testing::TempDir dir;
  EXPECT_THROW(WriteC3d(dir.file("x.c3d"), empty), Error);
  EXPECT_FALSE(std::filesystem::exists(dir.file("x.c3d")));
}

// ---------------------------------------------------------------------------------------------
// ROTATION group (docs/decisions.md "C3D rotations"): files built byte by byte with known
// matrices, read back exactly; written back by the writer in every processor and storage.

constexpr C3dProcessor kProcessors[] = {C3dProcessor::kIntel, C3dProcessor::kDec,
                                        C3dProcessor::kMips};

// The pose the reader must return for KnownRotationSample: the stored floats, translation
// from millimetres to metres; NaN for the invalid samples.
Eigen::Matrix4d ExpectedPose(int sample, int rotation, bool ieee, bool* valid) {
  const testing::RotationSample s = testing::KnownRotationSample(sample, rotation, ieee);
  Eigen::Matrix4d m;
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) m(i, j) = static_cast<double>(s.m[i][j]);
  }
  *valid = s.reliability >= 0 && m.allFinite();
  if (!*valid) return Eigen::Matrix4d::Constant(std::numeric_limits<double>::quiet_NaN());
  m.topRightCorner<3, 1>() *= 0.001;
  return m;
}

// Every sample of `r` equals KnownRotationSample (exactly; NaN where invalid).
void ExpectKnownRotations(const C3dRotations& r, int frames, int ratio, bool ieee) {
  ASSERT_EQ(r.num_rotations(), 2u);
  EXPECT_EQ(r.labels, (std::vector<std::string>{"PELVIS", "THIGH"}));
  EXPECT_EQ(r.descriptions, (std::vector<std::string>{"PELVIS pose", "THIGH pose"}));
  EXPECT_EQ(r.samples_per_frame, ratio);
  EXPECT_DOUBLE_EQ(r.rate_hz, 50.0 * ratio);
  ASSERT_EQ(r.num_samples(), static_cast<std::size_t>(frames * ratio));
  ASSERT_EQ(r.reliability.size(), r.poses.size());
  for (int s = 0; s < frames * ratio; ++s) {
    for (int k = 0; k < 2; ++k) {
      SCOPED_TRACE("sample " + std::to_string(s) + " rotation " + std::to_string(k));
      bool valid = false;
      const Eigen::Matrix4d want = ExpectedPose(s, k, ieee, &valid);
      const std::size_t i = static_cast<std::size_t>(s) * 2 + static_cast<std::size_t>(k);
      EXPECT_EQ(r.valid(static_cast<std::size_t>(s), static_cast<std::size_t>(k)), valid);
      if (valid) {
        EXPECT_EQ(r.poses[i], want) << r.poses[i];
        EXPECT_EQ(r.reliability[i], 0.25 * s);
      } else {
        EXPECT_TRUE(r.poses[i].array().isNaN().all()) << r.poses[i];
        EXPECT_EQ(r.reliability[i], -1.0);
      }
    }
  }
}

TEST(C3dRotations, RotationOnlyFileReadsKnownMatricesEveryProcessor) {
  for (C3dProcessor p : kProcessors) {
    SCOPED_TRACE(std::string(ToString(p)));
    const testing::RotationC3d built = testing::BuildRotationC3d(p, 0, -1.0f, 3, 2);
    const C3dFile f = ParseC3d(built.bytes, "rot.c3d");
    EXPECT_EQ(f.processor, p);
    EXPECT_EQ(f.data.num_markers(), 0u);
    EXPECT_EQ(f.data.num_frames(), 3u);
    EXPECT_TRUE(f.data.analog.empty());
    ExpectKnownRotations(f.rotations, 3, 2, p != C3dProcessor::kDec);
    // Sample 0 of rotation 0, element (0, 1) = −1 is the 5th stored float (column-major).
    EXPECT_EQ(f.rotations.poses[0](0, 1), -1.0);
    EXPECT_EQ(f.rotations.poses[0](1, 0), 1.0);
  }
}

TEST(C3dRotations, FloatsAfterInt16AndFloatPointAndAnalogData) {
  for (C3dProcessor p : kProcessors) {
    for (float scale : {0.5f, -1.0f}) {
      SCOPED_TRACE(std::string(ToString(p)) + " scale " + std::to_string(scale));
      const testing::RotationC3d built = testing::BuildRotationC3d(p, 3, scale, 4, 1, true);
      const C3dFile f = ParseC3d(built.bytes, "rot.c3d");
      EXPECT_EQ(f.storage, scale < 0 ? C3dStorage::kFloat : C3dStorage::kInt16);
      ASSERT_EQ(f.data.num_markers(), 3u);
      ASSERT_EQ(f.data.num_frames(), 4u);
      const double step = scale < 0 ? 1e-3 : 0.5e-3;
      for (std::size_t fr = 0; fr < 4; ++fr) {
        for (std::size_t m = 0; m < 3; ++m) {
          ASSERT_TRUE(f.data.valid(fr, m));
          EXPECT_NEAR(f.data.position(fr, m).x(), step * fr, 1e-12);
          EXPECT_NEAR(f.data.position(fr, m).y(), step * m, 1e-12);
        }
      }
      ASSERT_EQ(f.data.analog.num_channels(), 1u);
      EXPECT_EQ(f.data.analog.samples(7, 0), 3.0);
      ExpectKnownRotations(f.rotations, 4, 1, p != C3dProcessor::kDec);
    }
  }
}

TEST(C3dRotations, RoundTripEveryProcessorAndStorage) {
  const testing::RotationC3d built =
      testing::BuildRotationC3d(C3dProcessor::kIntel, 2, -1.0f, 3, 2, true);
  const C3dFile in = ParseC3d(built.bytes, "rot.c3d");
  for (C3dProcessor p : kProcessors) {
    for (C3dStorage s : {C3dStorage::kFloat, C3dStorage::kInt16}) {
      SCOPED_TRACE(std::string(ToString(p)) + " " + std::string(ToString(s)));
      C3dWriteOptions o;
      o.processor = p;
      o.storage = s;
      const std::string bytes = SerializeC3d(in.data, o, &in.parameters, &in.rotations);
      const C3dFile out = ParseC3d(bytes, "out.c3d");
      // IEEE NaNs and DEC zeros both read back as invalid: the same samples in every case.
      ExpectKnownRotations(out.rotations, 3, 2, true);
      EXPECT_EQ(out.data.num_markers(), 2u);
      EXPECT_NEAR(out.data.position(2, 1).x(), 2e-3, 1e-9);
      EXPECT_NEAR(out.data.analog.samples(5, 0), 2.0, 1e-3);  // int16: scaled
      // The rotation section starts at the block after the point/analog data.
      const C3dParameter* start = out.parameters.Find("ROTATION", "DATA_START");
      ASSERT_NE(start, nullptr);
      const std::size_t esize = s == C3dStorage::kFloat ? 4 : 2;
      const std::size_t point_bytes = 3 * (4 * 2 + 2) * esize;
      EXPECT_EQ(start->AsUint16s().front(),
                static_cast<int>(out.data_start_block + (point_bytes + 511) / 512));
      EXPECT_EQ(out.parameters.Find("ROTATION", "RATIO")->AsInt(), 2);
      EXPECT_EQ(out.parameters.Find("ROTATION", "USED")->AsInt(), 2);
      EXPECT_EQ(out.parameters.Find("ROTATION", "FRAMES")->AsInt(), 3);
      EXPECT_FLOAT_EQ(static_cast<float>(out.parameters.Find("ROTATION", "RATE")->AsDouble()),
                      100.0f);
    }
  }
}

TEST(C3dRotations, WrittenBytesAreColumnMajorFloats) {
  const testing::RotationC3d built =
      testing::BuildRotationC3d(C3dProcessor::kIntel, 0, -1.0f, 2, 1);
  const C3dFile in = ParseC3d(built.bytes, "rot.c3d");
  const std::string bytes = SerializeC3d(in.data, {}, &in.parameters, &in.rotations);
  const int block = in.parameters.Find("ROTATION", "DATA_START")->AsUint16s().front();
  const C3dFile out = ParseC3d(bytes, "out.c3d");
  const std::size_t pos = (static_cast<std::size_t>(
                               out.parameters.Find("ROTATION", "DATA_START")->AsUint16s().front()) -
                           1) *
                          512;
  EXPECT_GE(block, 2);
  // Intel float: every stored value of the first sample of rotation 0, then of rotation 1.
  for (int k = 0; k < 2; ++k) {
    const testing::RotationSample want = testing::KnownRotationSample(0, k, true);
    for (int v = 0; v < 17; ++v) {
      float got;
      std::memcpy(&got, bytes.data() + pos + 68 * k + 4 * v, 4);
      const float expected = v < 16 ? want.m[v % 4][v / 4] : want.reliability;
      EXPECT_EQ(got, expected) << "rotation " << k << " value " << v;
    }
  }
  // The original builder's bytes for the same samples are the same.
  EXPECT_EQ(bytes.substr(pos, 2 * 2 * 68), built.bytes.substr(built.rotation_data, 2 * 2 * 68));
}

TEST(C3dRotations, OutputUnitAppliesToTranslationsOnly) {
  const testing::RotationC3d built =
      testing::BuildRotationC3d(C3dProcessor::kIntel, 0, -1.0f, 2, 1);
  const C3dFile in = ParseC3d(built.bytes, "rot.c3d");
  C3dWriteOptions o;
  o.unit = LengthUnit::kMetre;
  const C3dFile out = ParseC3d(SerializeC3d(in.data, o, &in.parameters, &in.rotations), "m.c3d");
  EXPECT_EQ(out.data.source_unit(), LengthUnit::kMetre);
  ASSERT_EQ(out.rotations.poses.size(), in.rotations.poses.size());
  for (std::size_t i = 0; i < in.rotations.poses.size(); ++i) {
    if (in.rotations.reliability[i] < 0) continue;
    EXPECT_TRUE(out.rotations.poses[i].isApprox(in.rotations.poses[i], 1e-7))
        << out.rotations.poses[i];
    EXPECT_EQ(Eigen::Matrix3d(out.rotations.poses[i].topLeftCorner<3, 3>()),
              Eigen::Matrix3d(in.rotations.poses[i].topLeftCorner<3, 3>()));
  }
  // The translation is stored in metres: 0.0005 m, not 0.5.
  const std::size_t pos = (static_cast<std::size_t>(
                               out.parameters.Find("ROTATION", "DATA_START")->AsUint16s().front()) -
                           1) *
                          512;
  float tx;
  std::memcpy(&tx, SerializeC3d(in.data, o, &in.parameters, &in.rotations).data() + pos + 48, 4);
  EXPECT_FLOAT_EQ(tx, 0.0005f);
}

TEST(C3dRotations, WithoutRotationsTheKeptGroupIsDropped) {
  const testing::RotationC3d built =
      testing::BuildRotationC3d(C3dProcessor::kIntel, 2, -1.0f, 2, 1);
  const C3dFile in = ParseC3d(built.bytes, "rot.c3d");
  const C3dFile out = ParseC3d(SerializeC3d(in.data, {}, &in.parameters), "out.c3d");
  EXPECT_EQ(out.parameters.FindGroup("ROTATION"), nullptr);
  EXPECT_EQ(out.parameters.Find("ROTATION", "DATA_START"), nullptr);
  EXPECT_TRUE(out.rotations.empty());
  EXPECT_EQ(out.data.num_markers(), 2u);
  // Rotation-only data without its rotations is a file with nothing in it: the writer makes it,
  // the reader rejects it as before.
  const C3dFile rot_only =
      ParseC3d(testing::BuildRotationC3d(C3dProcessor::kIntel, 0, -1.0f, 2, 1).bytes, "r.c3d");
  const std::string empty = SerializeC3d(rot_only.data, {}, &rot_only.parameters);
  try {
    ParseC3d(empty, "empty.c3d");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
    EXPECT_NE(std::string(e.what()).find("neither points nor analog channels"), std::string::npos)
        << e.what();
  }
}

TEST(C3dRotations, WriterRejectsRotationsThatDoNotFitTheFrames) {
  const testing::RotationC3d built =
      testing::BuildRotationC3d(C3dProcessor::kIntel, 1, -1.0f, 2, 2);
  const C3dFile in = ParseC3d(built.bytes, "rot.c3d");
  const auto expect_usage = [&](const C3dRotations& r, const char* what) {
    try {
      SerializeC3d(in.data, {}, &in.parameters, &r);
      ADD_FAILURE() << what << ": no error";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), Error::Kind::kUsage) << what << ": " << e.what();
    }
  };
  C3dRotations r = in.rotations;
  r.rate_hz = 75.0;
  expect_usage(r, "rate not ratio × frame rate");
  r = in.rotations;
  r.poses.pop_back();
  expect_usage(r, "one pose missing");
  r = in.rotations;
  r.reliability.push_back(0.0);
  expect_usage(r, "one reliability too many");
  r = in.rotations;
  r.samples_per_frame = 0;
  expect_usage(r, "ratio 0");
  r = in.rotations;
  r.poses[0](0, 3) = 1e300;
  expect_usage(r, "translation beyond the float range");
  EXPECT_NO_THROW(SerializeC3d(in.data, {}, &in.parameters, &in.rotations));
}

TEST(C3dRotations, RotateRotationsTurnsValidPosesInTheLabFrame) {
  const testing::RotationC3d built =
      testing::BuildRotationC3d(C3dProcessor::kIntel, 0, -1.0f, 2, 2);
  C3dRotations r = ParseC3d(built.bytes, "rot.c3d").rotations;
  const C3dRotations before = r;
  Eigen::Matrix3d R;
  R << 1, 0, 0, 0, 0, 1, 0, -1, 0;  // Z-up to Y-up: (x, y, z) -> (x, z, -y)
  RotateRotations(R, &r);
  for (std::size_t i = 0; i < r.poses.size(); ++i) {
    if (before.reliability[i] < 0) {
      EXPECT_TRUE(r.poses[i].array().isNaN().all());
      continue;
    }
    const Eigen::Vector3d t = before.poses[i].topRightCorner<3, 1>();
    EXPECT_EQ(Eigen::Vector3d(r.poses[i].topRightCorner<3, 1>()),
              Eigen::Vector3d(t.x(), t.z(), -t.y()));
    EXPECT_EQ(Eigen::Matrix3d(r.poses[i].topLeftCorner<3, 3>()),
              Eigen::Matrix3d(R * before.poses[i].topLeftCorner<3, 3>()));
    EXPECT_EQ(r.poses[i].row(3), before.poses[i].row(3));
  }
}

}  // namespace
}  // namespace kt
