// libFuzzer target for the OpenSim readers (.osim models and IKTaskSet XML). Malformed input must
// end in kt::Error; anything else (crash, hang, sanitizer report) is a bug. A model that parses
// has passed Model::Validate; its forward kinematics at the default coordinates is evaluated to
// exercise the imported axes and functions.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "kinetrace/core/error.h"
#include "kinetrace/skeleton/ik_setup.h"
#include "kinetrace/skeleton/kinematics.h"
#include "kinetrace/skeleton/osim_import.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const kt::skeleton::OsimModel parsed = kt::skeleton::ParseOsimModel(text, "fuzz.osim");
    const Eigen::VectorXd q = parsed.model.DefaultCoordinates();
    const Eigen::Matrix3Xd x = kt::skeleton::ComputeMarkerPositions(parsed.model, q.data());
    if (static_cast<std::size_t>(x.cols()) != parsed.model.markers.size()) std::abort();
  } catch (const kt::Error&) {
  }
  try {
    kt::skeleton::IkSetup setup;
    kt::skeleton::ParseIkTaskSet(text, "fuzz.xml", &setup);
  } catch (const kt::Error&) {
  }
  return 0;
}
