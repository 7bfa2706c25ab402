#include <gtest/gtest.h>

#include "kinetrace/core/error.h"
#include "kinetrace/reconstruct/diagnose.h"

namespace kt::reconstruct {
namespace {

TEST(Verdict, FromStringInvertsToStringAndRejectsOtherText) {
  for (Verdict v : {Verdict::kRandom, Verdict::kSystematic}) {
    EXPECT_EQ(VerdictFromString(ToString(v)), v);
  }
  EXPECT_STREQ(ToString(VerdictOf(true)), "systematic");
  EXPECT_STREQ(ToString(VerdictOf(false)), "random");
  for (const char* bad : {"", "Random", "SYSTEMATIC", "insufficient"}) {
    try {
      VerdictFromString(bad);
      ADD_FAILURE() << "accepted '" << bad << "'";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
      EXPECT_NE(std::string(e.what()).find("random, systematic"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace kt::reconstruct
