// The marker-map checks made before a run: tag ids within their family, every tag on a segment
// of the body model with a marker the fit uses.
#include "kinetrace/pipeline/session_check.h"

#include <gtest/gtest.h>

#include <functional>
#include <string>

#include "kinetrace/core/error.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "test_support.h"

namespace {

kt::Session WithTags(std::vector<kt::SessionTag> tags) {
  kt::Session s;
  s.path = "session.toml";
  s.tag_size_m = 0.08;
  s.tags = std::move(tags);
  return s;
}

std::string ErrorOf(const std::function<void()>& f) {
  return kt::testing::ErrorMessage(f, kt::Error::Kind::kBadInput);
}

TEST(CheckMarkerMap, TagIdsMustExistInTheFamily) {
  EXPECT_NO_THROW(kt::pipeline::CheckMarkerMap(WithTags({{0, "pelvis"}, {586, "pelvis"}})));
  std::string e = ErrorOf([] { kt::pipeline::CheckMarkerMap(WithTags({{9999, "pelvis"}})); });
  EXPECT_NE(e.find("session.toml"), std::string::npos) << e;
  EXPECT_NE(e.find("tag id 9999 does not exist in tag36h11 (ids 0–586)"), std::string::npos) << e;
  kt::Session small = WithTags({{30, "pelvis"}});
  small.tag_family = "tag16h5";  // 30 codes
  e = ErrorOf([&] { kt::pipeline::CheckMarkerMap(small); });
  EXPECT_NE(e.find("ids 0–29"), std::string::npos) << e;
  small.tag_family = "tag99h1";
  e = ErrorOf([&] { kt::pipeline::CheckMarkerMap(small); });
  EXPECT_NE(e.find("not an AprilTag family"), std::string::npos) << e;
}

TEST(CheckModelCoversTags, EveryTagOnAModelSegmentWithItsMarkers) {
  kt::skeleton::BuiltinModelOptions o;
  o.first_tag_id = 0;
  const kt::skeleton::Model model = kt::skeleton::BuiltinLowerBodyModel(o);
  ASSERT_FALSE(model.tags.empty());
  const kt::skeleton::TagAttachment& t = model.tags.front();
  const std::string segment = model.segments[static_cast<std::size_t>(t.segment)].name;
  EXPECT_NO_THROW(kt::pipeline::CheckModelCoversTags(WithTags({{t.id, segment}}), model));
  std::string e = ErrorOf([&] {
    kt::pipeline::CheckModelCoversTags(WithTags({{t.id, "pelvs"}}), model);
  });
  EXPECT_NE(e.find("no segment 'pelvs'"), std::string::npos) << e;
  EXPECT_NE(e.find(segment), std::string::npos) << e;  // lists the model's segments
  // A tag id the model does not carry on that segment: its landmarks match no model marker.
  e = ErrorOf([&] { kt::pipeline::CheckModelCoversTags(WithTags({{500, segment}}), model); });
  EXPECT_NE(e.find("the fit would ignore it"), std::string::npos) << e;
}

}  // namespace
