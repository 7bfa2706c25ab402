#include "kinetrace/skeleton/ik_setup.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "test_support.h"

namespace kt::skeleton {
namespace {

namespace fs = std::filesystem;

std::string Folder() { return kt::testing::SharedData("opensim/gait2354_synthetic"); }

bool SameFile(const std::string& a, const std::string& b) {
  return fs::path(a).lexically_normal() == fs::path(b).lexically_normal();
}

TEST(IkSetup, Subject01SetupFile) {
  const std::string setup_path = Folder() + "/subject01_Setup_InverseKinematics.xml";
  const IkSetup s = ReadIkSetup(setup_path);
  EXPECT_EQ(s.name, "subject01");
  ASSERT_TRUE(s.time_range.has_value());
  EXPECT_DOUBLE_EQ(s.time_range->first, 0.4);
  EXPECT_DOUBLE_EQ(s.time_range->second, 1.6);
  EXPECT_DOUBLE_EQ(s.accuracy, 1e-5);
  EXPECT_DOUBLE_EQ(s.constraint_weight, 10.0);
  // Paths trimmed and resolved against the setup's folder; the blank coordinate_file stays empty.
  EXPECT_TRUE(SameFile(s.marker_file, Folder() + "/subject01_synthetic_marker_data.trc"))
      << s.marker_file;
  EXPECT_TRUE(fs::exists(s.marker_file)) << s.marker_file;
  EXPECT_TRUE(SameFile(s.model_file, Folder() + "/subject01_simbody.osim")) << s.model_file;
  EXPECT_TRUE(fs::exists(s.model_file));
  EXPECT_TRUE(SameFile(s.output_motion_file, Folder() + "/subject01_walk1_ik_test.mot"));
  EXPECT_TRUE(s.coordinate_file.empty());
  // Tasks from gait2354_IK_Tasks_uniform.xml: 31 marker tasks, all applied with weight 1, no
  // coordinate tasks; order as in the file.
  ASSERT_EQ(s.marker_tasks.size(), 31u);
  EXPECT_TRUE(s.coordinate_tasks.empty());
  EXPECT_EQ(s.marker_tasks.front().name, "Sternum");
  EXPECT_EQ(s.marker_tasks[4].name, "R.ASIS");
  EXPECT_EQ(s.marker_tasks[13].name, "R.Heel");
  EXPECT_EQ(s.marker_tasks.back().name, "L.Toe.Tip");
  for (const IkMarkerTask& t : s.marker_tasks) {
    EXPECT_TRUE(t.apply) << t.name;
    EXPECT_EQ(t.weight, 1.0) << t.name;
  }
}

TEST(IkSetup, InlineTasksAndCoordinateTasks) {
  const std::string xml = R"(<?xml version="1.0"?>
<OpenSimDocument Version="40000">
  <InverseKinematicsTool name="trial">
    <model_file>  models/m.osim </model_file>
    <marker_file>/abs/markers.trc</marker_file>
    <coordinate_file></coordinate_file>
    <accuracy>1e-6</accuracy>
    <constraint_weight>Infinity</constraint_weight>
    <time_range> 0 2.5</time_range>
    <IKTaskSet><objects>
      <IKMarkerTask name="A"><apply>false</apply><weight>5</weight></IKMarkerTask>
      <IKMarkerTask name="B"><weight>0.25</weight></IKMarkerTask>
      <IKCoordinateTask name="knee"><apply>true</apply><weight>2</weight>
        <value_type>manual_value</value_type><value>-0.5</value></IKCoordinateTask>
      <IKCoordinateTask name="hip"><value_type>from_file</value_type></IKCoordinateTask>
      <IKCoordinateTask name="ankle"/>
    </objects></IKTaskSet>
  </InverseKinematicsTool>
</OpenSimDocument>)";
  const IkSetup s = ParseIkSetup(xml, "/data/session/setup.xml");
  EXPECT_EQ(s.name, "trial");
  EXPECT_EQ(s.model_file, "/data/session/models/m.osim");
  EXPECT_EQ(s.marker_file, "/abs/markers.trc");
  EXPECT_TRUE(s.coordinate_file.empty());
  EXPECT_TRUE(s.output_motion_file.empty());
  EXPECT_EQ(s.accuracy, 1e-6);
  EXPECT_TRUE(std::isinf(s.constraint_weight));
  ASSERT_TRUE(s.time_range.has_value());
  EXPECT_EQ(s.time_range->first, 0.0);
  EXPECT_EQ(s.time_range->second, 2.5);
  ASSERT_EQ(s.marker_tasks.size(), 2u);
  EXPECT_FALSE(s.marker_tasks[0].apply);
  EXPECT_EQ(s.marker_tasks[0].weight, 5.0);
  EXPECT_TRUE(s.marker_tasks[1].apply);
  EXPECT_EQ(s.marker_tasks[1].weight, 0.25);
  ASSERT_EQ(s.coordinate_tasks.size(), 3u);
  using VT = IkCoordinateTask::ValueType;
  EXPECT_EQ(s.coordinate_tasks[0].name, "knee");
  EXPECT_EQ(s.coordinate_tasks[0].value_type, VT::kManualValue);
  EXPECT_EQ(s.coordinate_tasks[0].value, -0.5);
  EXPECT_EQ(s.coordinate_tasks[0].weight, 2.0);
  EXPECT_EQ(s.coordinate_tasks[1].value_type, VT::kFromFile);
  EXPECT_EQ(s.coordinate_tasks[2].value_type, VT::kDefaultValue);
  EXPECT_EQ(s.coordinate_tasks[2].weight, 0.0);
}

TEST(IkSetup, TaskFileRelativeToSetupFolderAndInlineOverride) {
  kt::testing::TempDir dir;
  fs::create_directories(dir.path() / "tasks");
  WriteFileAtomically(dir.file("tasks/t.xml"), R"(<IKTaskSet name="x"><objects>
    <IKMarkerTask name="A"><weight>3</weight></IKMarkerTask>
    <IKMarkerTask name="B"><weight>4</weight></IKMarkerTask></objects></IKTaskSet>)");
  WriteFileAtomically(dir.file("setup.xml"), R"(<OpenSimDocument><InverseKinematicsTool>
    <IKTaskSet file=" tasks/t.xml "><objects>
      <IKMarkerTask name="B"><weight>9</weight></IKMarkerTask></objects></IKTaskSet>
    </InverseKinematicsTool></OpenSimDocument>)");
  const IkSetup s = ReadIkSetup(dir.file("setup.xml"));
  ASSERT_EQ(s.marker_tasks.size(), 2u);
  EXPECT_EQ(s.marker_tasks[0].weight, 3.0);
  EXPECT_EQ(s.marker_tasks[1].name, "B");
  EXPECT_EQ(s.marker_tasks[1].weight, 9.0);  // the inline task replaces the file's
  EXPECT_EQ(s.accuracy, 1e-5);               // defaults when absent
  EXPECT_FALSE(s.time_range.has_value());
}

TEST(IkSetup, Errors) {
  auto error_of = [](const std::string& xml) -> Error {
    try {
      ParseIkSetup(xml, "setup.xml");
    } catch (const Error& e) {
      return e;
    }
    ADD_FAILURE() << "no error for " << xml;
    return Error::Internal("none");
  };
  const Error e1 = error_of("<InverseKinematicsTool><accuracy>1e-5</accur");
  EXPECT_EQ(e1.kind(), Error::Kind::kBadInput);
  EXPECT_TRUE(e1.byte_offset().has_value());
  EXPECT_EQ(e1.file(), "setup.xml");
  EXPECT_EQ(error_of("<Other/>").kind(), Error::Kind::kBadInput);
  const Error e2 =
      error_of("<InverseKinematicsTool><time_range>1</time_range></InverseKinematicsTool>");
  EXPECT_NE(e2.message().find("time_range"), std::string::npos) << e2.what();
  const Error e3 = error_of(
      "<InverseKinematicsTool><IKTaskSet><objects><IKCoordinateTask name=\"k\"><value_type>"
      "guess</value_type></IKCoordinateTask></objects></IKTaskSet></InverseKinematicsTool>");
  EXPECT_NE(e3.message().find("value_type"), std::string::npos) << e3.what();
  EXPECT_EQ(
      error_of("<InverseKinematicsTool><accuracy>0</accuracy></InverseKinematicsTool>").kind(),
      Error::Kind::kBadInput);
  // A task file that does not exist: kIo naming it.
  const Error e4 =
      error_of("<InverseKinematicsTool><IKTaskSet file=\"missing.xml\"/></InverseKinematicsTool>");
  EXPECT_EQ(e4.kind(), Error::Kind::kIo);
  EXPECT_NE(std::string(e4.what()).find("missing.xml"), std::string::npos);
}

}  // namespace
}  // namespace kt::skeleton
