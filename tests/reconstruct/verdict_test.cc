#include <gtest/gtest.h>

#include <iterator>
#include <set>
#include <string>

#include "kinetrace/core/error.h"
#include "kinetrace/reconstruct/diagnose.h"
#include "test_support.h"

namespace kt::reconstruct {
namespace {

// `parse` (of the spelling `bad`) must fail with bad input listing the valid spellings.
template <typename F>
void ExpectRejected(F parse, const char* bad, const char* listed) {
  const std::string m = kt::testing::ErrorMessage(parse, Error::Kind::kBadInput);
  EXPECT_NE(m.find(listed), std::string::npos) << "'" << bad << "': " << m;
}

TEST(Verdict, FromStringInvertsToStringAndRejectsOtherText) {
  for (Verdict v : {Verdict::kRandom, Verdict::kSystematic, Verdict::kInsufficient}) {
    EXPECT_EQ(VerdictFromString(ToString(v)), v);
  }
  EXPECT_STREQ(ToString(Verdict::kInsufficient), "insufficient");
  EXPECT_STREQ(ToString(VerdictOf(true)), "systematic");
  EXPECT_STREQ(ToString(VerdictOf(false)), "random");
  EXPECT_STREQ(ToString(VerdictOf(false, true)), "insufficient");
  EXPECT_STREQ(ToString(VerdictOf(true, true)), "systematic");  // evidence stays evidence
  for (const char* bad : {"", "Random", "SYSTEMATIC", "Insufficient", "insufficient data"}) {
    ExpectRejected([&] { VerdictFromString(bad); }, bad, "random, systematic, insufficient");
  }
}

TEST(ErrorKind, FromStringInvertsToStringAndRejectsOtherText) {
  const ErrorKind all[] = {
      ErrorKind::kNone,       ErrorKind::kCameraPose,  ErrorKind::kCameraBias,
      ErrorKind::kTimeOffset, ErrorKind::kDistortion,  ErrorKind::kOutliers,
      ErrorKind::kScale,      ErrorKind::kUnexplained, ErrorKind::kRollingShutter,
      ErrorKind::kSoftTissue, ErrorKind::kCameraNoise};
  std::set<std::string> spellings;
  for (ErrorKind k : all) {
    EXPECT_EQ(ErrorKindFromString(ToString(k)), k) << ToString(k);
    spellings.insert(ToString(k));
  }
  EXPECT_EQ(spellings.size(), std::size(all));
  EXPECT_STREQ(ToString(ErrorKind::kNone), "");  // the JSON writes null
  EXPECT_STREQ(ToString(ErrorKind::kCameraPose), "camera_pose");
  EXPECT_STREQ(ToString(ErrorKind::kUnexplained), "unexplained");
  for (const char* bad : {"Camera_Pose", "camera-bias", "intrinsics", "random", " scale"}) {
    ExpectRejected([&] { ErrorKindFromString(bad); }, bad, "camera_pose, camera_bias");
  }
}

}  // namespace
}  // namespace kt::reconstruct
