#include "kinetrace/skeleton/model_io.h"

#include <gtest/gtest.h>

#include "kinetrace/core/error.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/skeleton/model_toml.h"
#include "test_support.h"

namespace kt::skeleton {
namespace {

TEST(ModelIo, ReadsByExtension) {
  std::vector<std::string> ignored;
  const Model osim = ReadModelFile(
      kt::testing::SharedData("opensim/gait2354_synthetic/subject01_simbody.osim"), &ignored);
  EXPECT_EQ(osim.coordinates.size(), 23u);
  ASSERT_EQ(ignored.size(), 1u);
  EXPECT_NE(ignored[0].find("Thelen2003Muscle"), std::string::npos);

  kt::testing::TempDir dir;
  const std::string path = (dir.path() / "m.toml").string();
  WriteModelToml(BuiltinLowerBodyModel(), path);
  const Model toml = ReadModelFile(path, &ignored);
  EXPECT_TRUE(ignored.empty());
  EXPECT_EQ(toml.tags.size(), BuiltinLowerBodyModel().tags.size());
  EXPECT_THROW(ReadModelFile((dir.path() / "m.xml").string()), kt::Error);
}

}  // namespace
}  // namespace kt::skeleton
