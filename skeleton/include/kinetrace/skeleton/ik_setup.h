// OpenSim's inverse-kinematics setup XML (InverseKinematicsTool, also the misspelled
// "InverseKinemtaticsTool" of old files) and its IKTaskSet.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace kt::skeleton {

struct IkMarkerTask {
  std::string name;  // marker name
  bool apply = true;
  double weight = 1.0;
};

struct IkCoordinateTask {
  enum class ValueType { kDefaultValue, kManualValue, kFromFile };
  std::string name;  // coordinate name
  bool apply = true;
  double weight = 0.0;
  ValueType value_type = ValueType::kDefaultValue;
  // kManualValue: the target in the coordinate's internal unit as OpenSim stores it in the XML
  // (radians for rotational coordinates, metres for translational).
  double value = 0.0;
};

struct IkSetup {
  std::string name;
  // File paths as written in the XML, resolved relative to the setup file's folder (empty when
  // not given).
  std::string model_file;
  std::string marker_file;
  std::string coordinate_file;
  std::string output_motion_file;
  double accuracy = 1e-5;
  double constraint_weight = 20.0;
  std::optional<std::pair<double, double>> time_range;  // seconds
  std::vector<IkMarkerTask> marker_tasks;
  std::vector<IkCoordinateTask> coordinate_tasks;
};

// Parses setup XML text; `source` is the file's path (errors name it; relative paths in it are
// resolved against its folder). An <IKTaskSet file="…"> is read from that file; tasks given
// inline are read as well. Throws kt::Error (kBadInput / kIo).
IkSetup ParseIkSetup(std::string_view xml, const std::string& source);
IkSetup ReadIkSetup(const std::string& path);

// Parses a standalone IKTaskSet XML file (e.g. gait2354_IK_Tasks_uniform.xml) and appends its
// tasks to `setup`; a task whose name is already there replaces the earlier one (so inline
// tasks of a setup override those of its task file).
void ParseIkTaskSet(std::string_view xml, const std::string& source, IkSetup* setup);

}  // namespace kt::skeleton
