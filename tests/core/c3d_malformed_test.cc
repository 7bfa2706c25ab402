// Malformed C3D input: every case must throw kt::Error (kBadInput) naming the file and a byte
// offset, never crash, hang or allocate without bound.
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "c3d_test_builder.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/file_util.h"
#include "test_support.h"

namespace kt {
namespace {

using testing::C3dBuilder;
using testing::MinimalC3d;

constexpr const char* kName = "broken-input.c3d";

// Parses and expects a kt::Error of kind kBadInput whose message names the file.
void ExpectBadInput(const std::string& bytes, const std::string& what) {
  try {
    ParseC3d(bytes, kName);
    ADD_FAILURE() << what << ": no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kBadInput) << what << ": " << e.what();
    EXPECT_EQ(e.file(), kName) << what;
    EXPECT_TRUE(e.byte_offset().has_value()) << what << ": " << e.what();
    EXPECT_NE(std::string(e.what()).find(kName), std::string::npos) << what << ": " << e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << what << ": wrong exception type: " << e.what();
  }
}

// The index of the first record whose name is `name`, in the order MinimalC3d adds them:
// 0 POINT group, 1 USED, 2 FRAMES, 3 SCALE, 4 RATE, 5 UNITS, 6 LABELS.
constexpr std::size_t kUsedRecord = 1;

struct Case {
  const char* name;
  std::function<std::string()> make;
};

std::string Minimal() { return MinimalC3d(2, 3, 1.0f, 0x0101).Build(); }

// A valid rotation-only file (2 rotations, 3 frames, 2 samples per frame) and one whose
// ROTATION:DATA_START is `block`.
testing::RotationC3d Rotations() {
  return testing::BuildRotationC3d(C3dProcessor::kIntel, 0, -1.0f, 3, 2);
}
std::string RotationsWithDataStart(int block) {
  testing::RotationC3d r = Rotations();
  r.builder.PutU16(&r.bytes, r.builder.value_offset(r.data_start_record),
                   static_cast<std::uint16_t>(block));
  return r.bytes;
}

const std::vector<Case>& Cases() {
  static const std::vector<Case> cases = {
      {"empty file", [] { return std::string(); }},
      {"shorter than the header", [] { return Minimal().substr(0, 300); }},
      {"header only", [] { return Minimal().substr(0, 512); }},
      {"bad key byte",
       [] {
         std::string s = Minimal();
         s[1] = 0x51;
         return s;
       }},
      {"parameter block 0",
       [] {
         std::string s = Minimal();
         s[0] = 0;
         return s;
       }},
      {"parameter block beyond the file",
       [] {
         std::string s = Minimal();
         s[0] = static_cast<char>(200);
         return s;
       }},
      {"unknown processor byte",
       [] {
         std::string s = Minimal();
         s[512 + 3] = static_cast<char>(83 + 7);
         return s;
       }},
      {"processor byte zero",
       [] {
         std::string s = Minimal();
         s[512 + 3] = 0;
         return s;
       }},
      {"parameter offset outside the file",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         std::string s = b.Build();
         b.PutI16(&s, b.offset_field(kUsedRecord), 30000);
         return s;
       }},
      {"parameter offset pointing backwards (cycle)",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         std::string s = b.Build();
         b.PutI16(&s, b.offset_field(kUsedRecord + 2), -12);
         return s;
       }},
      {"parameter offset pointing at itself",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         std::string s = b.Build();
         b.PutI16(&s, b.offset_field(kUsedRecord), -2 - 4);  // back to the record start
         return s;
       }},
      {"zero offset on the first record, header without rate",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.HeaderFloat(11, 0.0f);
         std::string s = b.Build();
         b.PutI16(&s, b.offset_field(0), 0);  // records end after the POINT group
         return s;
       }},
      {"absurd dimensions",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Group(2, "HUGE");
         b.Floats(2, "ARRAY", {1.0f}, {255, 255, 255, 255, 255, 255, 255});
         return b.Build().substr(0, 4096);
       }},
      {"eight dimensions",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Group(2, "G");
         b.Floats(2, "A", {1.0f}, {1, 1, 1, 1, 1, 1, 1, 1});
         return b.Build();
       }},
      {"unknown parameter type",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         std::string s = b.Build();
         s[s.find("USED") + 4 + 2] = 3;
         return s;
       }},
      {"name running past the end",
       [] {
         std::string s = Minimal().substr(0, 1024);
         s[516] = 127;  // first record name length 127: fine, still inside
         s.resize(516 + 60);
         return s;
       }},
      {"DATA_START beyond the file",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Word(9, 5000);
         return b.Build();
       }},
      {"DATA_START zero with no parameter",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Word(9, 0);
         return b.Build();
       }},
      {"DATA_START one",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Word(9, 1);
         return b.Build();
       }},
      {"frames beyond the data",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Int16s(1, "FRAMES", {30000});
         return b.Build();
       }},
      {"zero frames",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Int16s(1, "FRAMES", {0});
         return b.Build();
       }},
      {"negative POINT:USED",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Int16s(1, "USED", {-5});
         return b.Build();
       }},
      {"huge POINT:USED",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Int16s(1, "USED", {32000});
         return b.Build();
       }},
      {"no points and no analog",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Int16s(1, "USED", {0});
         return b.Build();
       }},
      {"negative ANALOG:USED",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Group(2, "ANALOG");
         b.Int16s(2, "USED", {-1});
         return b.Build();
       }},
      {"analog values not a multiple of ANALOG:USED",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Word(3, 5);
         b.Group(2, "ANALOG");
         b.Int16s(2, "USED", {2});
         return b.Build();
       }},
      {"analog channels without samples per frame",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Group(2, "ANALOG");
         b.Int16s(2, "USED", {2});
         return b.Build();
       }},
      {"negative rate",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Floats(1, "RATE", {-50.0f});
         return b.Build();
       }},
      {"NaN rate",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Floats(1, "RATE", {std::numeric_limits<float>::quiet_NaN()});
         return b.Build();
       }},
      {"zero scale",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Floats(1, "SCALE", {0.0f});
         return b.Build();
       }},
      {"unknown units",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.String(1, "UNITS", "furlongs");
         return b.Build();
       }},
      {"POINT:USED stored as text",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.String(1, "USED", "two");
         return b.Build();
       }},
      {"LONG_FRAMES beyond the data",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Int16s(1, "FRAMES", {-1});
         b.Floats(1, "LONG_FRAMES", {4e9f});
         return b.Build();
       }},
      {"LONG_FRAMES negative",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Int16s(1, "FRAMES", {-1});
         b.Floats(1, "LONG_FRAMES", {-3.0f});
         return b.Build();
       }},
      {"TRIAL fields beyond the data",
       [] {
         C3dBuilder b = MinimalC3d(2, 3, 1.0f);
         b.Int16s(1, "FRAMES", {-1});
         b.Group(2, "TRIAL");
         b.Int16s(2, "ACTUAL_START_FIELD", {1, 0});
         b.Int16s(2, "ACTUAL_END_FIELD", {0, 0x7FFF});
         return b.Build();
       }},
      {"float data truncated mid-frame",
       [] {
         const std::string s = MinimalC3d(2, 3, -1.0f).Build();
         return s.substr(0, s.size() - 6);
       }},
      {"no points, analog channels or rotations",
       [] {
         testing::RotationC3d r = Rotations();
         r.builder.PutI16(&r.bytes, r.builder.value_offset(r.data_start_record - 6), 0);
         return r.bytes;
       }},
      {"ROTATION:DATA_START beyond the file", [] { return RotationsWithDataStart(60000); }},
      {"ROTATION:DATA_START 1 (the header)", [] { return RotationsWithDataStart(1); }},
      {"ROTATION:DATA_START 0", [] { return RotationsWithDataStart(0); }},
      {"ROTATION:DATA_START inside the point data",
       [] {
         testing::RotationC3d r = testing::BuildRotationC3d(C3dProcessor::kIntel, 40, -1.0f, 4, 1);
         r.builder.PutU16(&r.bytes, r.builder.value_offset(r.data_start_record),
                          static_cast<std::uint16_t>(r.builder.data_start_block()));
         return r.bytes;
       }},
      {"ROTATION:DATA_START missing",
       [] {
         testing::RotationC3d r = Rotations();
         r.bytes[r.builder.offset_field(r.data_start_record) - 1] = 'X';  // DATA_STARX
         return r.bytes;
       }},
      {"ROTATION:RATIO 0",
       [] {
         testing::RotationC3d r = Rotations();
         r.builder.PutI16(&r.bytes, r.builder.value_offset(r.data_start_record - 5), 0);
         return r.bytes;
       }},
      {"ROTATION:RATIO negative",
       [] {
         testing::RotationC3d r = Rotations();
         r.builder.PutI16(&r.bytes, r.builder.value_offset(r.data_start_record - 5), -2);
         return r.bytes;
       }},
      {"ROTATION:RATIO too large for the file",
       [] {
         testing::RotationC3d r = Rotations();
         r.builder.PutI16(&r.bytes, r.builder.value_offset(r.data_start_record - 5), 3);
         return r.bytes;
       }},
      {"ROTATION:USED negative",
       [] {
         testing::RotationC3d r = Rotations();
         r.builder.PutI16(&r.bytes, r.builder.value_offset(r.data_start_record - 6), -1);
         return r.bytes;
       }},
      {"ROTATION:USED too large for the file",
       [] {
         testing::RotationC3d r = Rotations();
         r.builder.PutI16(&r.bytes, r.builder.value_offset(r.data_start_record - 6), 32767);
         return r.bytes;
       }},
      {"rotation data truncated mid-sample",
       [] {
         const std::string s = Rotations().bytes;
         return s.substr(0, s.size() - 10);
       }},
  };
  return cases;
}

TEST(C3dMalformed, EveryCaseThrowsBadInputNamingTheFile) {
  // The unmodified base file parses: the cases fail for the reason they name.
  EXPECT_NO_THROW(ParseC3d(Minimal(), kName));
  EXPECT_NO_THROW(ParseC3d(MinimalC3d(2, 3, -1.0f).Build(), kName));
  EXPECT_NO_THROW(ParseC3d(Rotations().bytes, kName));
  EXPECT_NO_THROW(
      ParseC3d(testing::BuildRotationC3d(C3dProcessor::kIntel, 40, -1.0f, 4, 1).bytes, kName));
  for (const Case& c : Cases()) ExpectBadInput(c.make(), c.name);
}

TEST(C3dMalformed, RotationErrorsGiveTheParameterOffset) {
  // The error points at the parameter record at fault (its first byte) and names it.
  const auto expect_at = [](const std::string& bytes, std::size_t offset, const char* text) {
    try {
      ParseC3d(bytes, kName);
      ADD_FAILURE() << text << ": no error";
    } catch (const Error& e) {
      ASSERT_TRUE(e.byte_offset().has_value()) << e.what();
      EXPECT_EQ(*e.byte_offset(), static_cast<std::int64_t>(offset)) << e.what();
      EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
    }
  };
  testing::RotationC3d r = Rotations();
  // A record starts 2 + name length bytes before its offset field.
  const auto record_start = [&](std::size_t record, std::size_t name_length) {
    return r.builder.offset_field(record) - 2 - name_length;
  };
  expect_at(RotationsWithDataStart(60000), record_start(r.data_start_record, 10),
            "ROTATION:DATA_START block 60000 is beyond the end of the file");
  std::string s = r.bytes;
  r.builder.PutI16(&s, r.builder.value_offset(r.data_start_record - 5), 0);
  expect_at(s, record_start(r.data_start_record - 5, 5), "ROTATION:RATIO is 0");
  s = r.bytes;
  r.builder.PutI16(&s, r.builder.value_offset(r.data_start_record - 6), -1);
  expect_at(s, record_start(r.data_start_record - 6, 4), "ROTATION:USED is negative");
  s = r.bytes;
  r.builder.PutI16(&s, r.builder.value_offset(r.data_start_record - 6), 3);
  expect_at(s, record_start(r.data_start_record, 10), "do not fit");
}

TEST(C3dMalformed, ErrorsGiveTheByteOffset) {
  std::string s = Minimal();
  s[1] = 0x51;
  try {
    ParseC3d(s, kName);
    FAIL();
  } catch (const Error& e) {
    ASSERT_TRUE(e.byte_offset().has_value());
    EXPECT_EQ(*e.byte_offset(), 1);
  }
  s = Minimal();
  s[512 + 3] = 1;
  try {
    ParseC3d(s, kName);
    FAIL();
  } catch (const Error& e) {
    ASSERT_TRUE(e.byte_offset().has_value());
    EXPECT_EQ(*e.byte_offset(), 515);
  }
}

// A real file cut at every 512-byte boundary and a few odd offsets: an error when the cut
// removes anything the file needs, the same trial when it only removes padding.
void TruncateEverywhere(const std::string& relative) {
  SCOPED_TRACE(relative);
  const std::string full = ReadFileToString(testing::SharedData(relative));
  const C3dFile whole = ParseC3d(full, kName);
  const std::size_t frame_values =
      4 * whole.data.num_markers() +
      whole.analog_samples_per_frame * whole.data.analog.num_channels();
  const std::size_t esize = whole.storage == C3dStorage::kFloat ? 4 : 2;
  const std::size_t needed =
      (whole.data_start_block - 1) * 512 + whole.data.num_frames() * frame_values * esize;
  ASSERT_LE(needed, full.size());
  std::vector<std::size_t> cuts;
  for (std::size_t n = 0; n < full.size(); n += 512) cuts.push_back(n);
  for (std::size_t n : {1, 3, 511, 513, 515, 517, 700, 1031}) cuts.push_back(n);
  cuts.push_back(needed - 1);
  cuts.push_back(needed);
  for (std::size_t n : cuts) {
    const std::string part = full.substr(0, n);
    if (n >= needed) {
      const C3dFile f = ParseC3d(part, kName);
      EXPECT_EQ(f.data.num_frames(), whole.data.num_frames());
    } else {
      ExpectBadInput(part, "cut at " + std::to_string(n));
    }
  }
}

TEST(C3dMalformed, TruncatedViconFloat) {
  TruncateEverywhere("c3d/c3d_org_sample32/vicon_zerowire.c3d");
}
TEST(C3dMalformed, TruncatedDecFloat) { TruncateEverywhere("c3d/c3d_org_sample01/Eb015vr.c3d"); }
TEST(C3dMalformed, TruncatedMipsInt) { TruncateEverywhere("c3d/c3d_org_sample01/Eb015si.c3d"); }
TEST(C3dMalformed, TruncatedDecIntUnpadded) {
  TruncateEverywhere("c3d/c3d_org_sample03/gait-raw.c3d");
}

TEST(C3dMalformed, EveryByteOfAParameterHeaderCorrupted) {
  // Flip each byte of the header block and the parameter section to several values: any
  // outcome is fine except a crash, a hang or an exception other than kt::Error.
  const std::string base = MinimalC3d(3, 4, 1.0f, 0x0203).Build();
  const std::size_t end = std::min<std::size_t>(base.size(), 1024);
  std::size_t errors = 0;
  for (std::size_t i = 0; i < end; ++i) {
    for (int v : {0x00, 0x7F, 0x80, 0xFF}) {
      std::string s = base;
      s[i] = static_cast<char>(v);
      try {
        ParseC3d(s, kName);
      } catch (const Error& e) {
        ++errors;
        EXPECT_EQ(e.file(), kName);
      }
    }
  }
  EXPECT_GT(errors, 0u);
}

// Regenerates the fuzz seed corpus (run explicitly:
//   kt_core_tests --gtest_also_run_disabled_tests --gtest_filter='*RegenerateFuzzCorpus'):
// tiny files from the writer for every processor × storage, one hand-built file with the
// reader's quirks, and a selection of the malformed cases above as bad_*.
TEST(C3dMalformed, DISABLED_RegenerateFuzzCorpus) {
  const std::filesystem::path dir = std::filesystem::path(KT_SOURCE_DIR) / "fuzz/corpus/c3d";
  std::filesystem::create_directories(dir);
  MarkerTrajectories d(3, {"LASI", "RASI"}, TimeBase::Constant(50.0, 0.04));
  d.set_source_unit(LengthUnit::kMillimetre);
  for (std::size_t f = 0; f < 3; ++f) {
    d.SetSample(f, 0, Eigen::Vector3d(0.1 * f, 0.2, 0.9), 1.2e-3, 0x0B);
    if (f != 1) d.SetSample(f, 1, Eigen::Vector3d(-0.1, 0.3 * f, 1.0), 0.4e-3, 0x06);
  }
  d.analog.rate_hz = 100.0;
  d.analog.labels = {"FZ"};
  d.analog.units = {"N"};
  d.analog.samples = Eigen::MatrixXd::Constant(6, 1, 12.5);
  d.events = {{"Foot Strike", "Left", 0.06}};
  for (C3dProcessor p : {C3dProcessor::kIntel, C3dProcessor::kDec, C3dProcessor::kMips}) {
    for (C3dStorage s : {C3dStorage::kFloat, C3dStorage::kInt16}) {
      C3dWriteOptions o;
      o.processor = p;
      o.storage = s;
      const std::string name =
          "good_" + std::string(ToString(p)) + "_" + std::string(ToString(s)) + ".c3d";
      WriteFileAtomically((dir / name).string(), SerializeC3d(d, o));
    }
  }
  {
    C3dBuilder b = MinimalC3d(2, 2, 0.5f, 0x0102, C3dProcessor::kMips);
    b.Strings(1, "LABELS", {"A", "A", "SPARE"}, 5);  // duplicate, longer than USED
    b.Int16s(3, "X", {1, 2});
    b.Group(3, "LATE", "group after its parameter", true);
    WriteFileAtomically((dir / "good_quirks_mips.c3d").string(), b.Build());
  }
  WriteFileAtomically((dir / "good_rotations_intel.c3d").string(),
                      testing::BuildRotationC3d(C3dProcessor::kIntel, 1, -1.0f, 2, 2).bytes);
  const std::vector<std::string> picked = {"shorter than the header",
                                           "ROTATION:DATA_START beyond the file",
                                           "bad key byte",
                                           "unknown processor byte",
                                           "parameter offset outside the file",
                                           "parameter offset pointing backwards (cycle)",
                                           "absurd dimensions",
                                           "DATA_START beyond the file",
                                           "frames beyond the data",
                                           "negative POINT:USED",
                                           "LONG_FRAMES beyond the data",
                                           "float data truncated mid-frame"};
  for (const Case& c : Cases()) {
    if (std::find(picked.begin(), picked.end(), c.name) == picked.end()) continue;
    std::string slug;
    for (const char* q = c.name; *q; ++q) {
      const unsigned char ch = static_cast<unsigned char>(*q);
      if (std::isalnum(ch)) {
        slug.push_back(static_cast<char>(std::tolower(ch)));
      } else if (!slug.empty() && slug.back() != '_') {
        slug.push_back('_');
      }
    }
    while (!slug.empty() && slug.back() == '_') slug.pop_back();
    WriteFileAtomically((dir / ("bad_" + slug + ".c3d")).string(), c.make());
  }
}

// The checked-in fuzz seeds: bad_* must be rejected, the others must parse.
TEST(C3dMalformed, FuzzSeedCorpus) {
  const std::filesystem::path dir = std::filesystem::path(KT_SOURCE_DIR) / "fuzz/corpus/c3d";
  ASSERT_TRUE(std::filesystem::is_directory(dir));
  std::size_t good = 0, bad = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    const std::string bytes = ReadFileToString(entry.path().string());
    EXPECT_LT(bytes.size(), 20u * 1024u) << name;
    if (name.rfind("bad_", 0) == 0) {
      ++bad;
      ExpectBadInput(bytes, name);
    } else {
      ++good;
      EXPECT_NO_THROW(ParseC3d(bytes, name)) << name;
    }
  }
  EXPECT_GE(good, 4u);
  EXPECT_GE(bad, 4u);
}

}  // namespace
}  // namespace kt
