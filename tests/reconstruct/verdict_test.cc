#include <gtest/gtest.h>

#include <iterator>
#include <set>
#include <string>

#include "kinetrace/core/error.h"
#include "kinetrace/reconstruct/diagnose.h"

namespace kt::reconstruct {
namespace {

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
    try {
      VerdictFromString(bad);
      ADD_FAILURE() << "accepted '" << bad << "'";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
      EXPECT_NE(std::string(e.what()).find("random, systematic, insufficient"), std::string::npos)
          << e.what();
    }
  }
}

TEST(ErrorKind, FromStringInvertsToStringAndRejectsOtherText) {
  const ErrorKind all[] = {ErrorKind::kNone,       ErrorKind::kCameraPose, ErrorKind::kCameraBias,
                           ErrorKind::kTimeOffset, ErrorKind::kDistortion, ErrorKind::kOutliers,
                           ErrorKind::kScale,      ErrorKind::kUnexplained};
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
    try {
      ErrorKindFromString(bad);
      ADD_FAILURE() << "accepted '" << bad << "'";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
      EXPECT_NE(std::string(e.what()).find("camera_pose, camera_bias"), std::string::npos)
          << e.what();
    }
  }
}

}  // namespace
}  // namespace kt::reconstruct
