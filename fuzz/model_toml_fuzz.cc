// Fuzzes the body-model TOML reader, then the writer and forward kinematics on every model it
// accepts (the written text must parse again).
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "kinetrace/core/error.h"
#include "kinetrace/skeleton/kinematics.h"
#include "kinetrace/skeleton/model_toml.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  kt::skeleton::Model model;
  try {
    model = kt::skeleton::ParseModelToml(text, "fuzz.toml");
  } catch (const kt::Error&) {
    return 0;  // malformed input: expected
  }
  const Eigen::VectorXd q = model.DefaultCoordinates();
  (void)kt::skeleton::ComputeMarkerPositions(model, q.data());
  // A model the reader accepted is valid, so the writer must succeed and its text parse again.
  const std::string again = kt::skeleton::SerializeModelToml(model);
  (void)kt::skeleton::ParseModelToml(again, "fuzz-again.toml");
  return 0;
}
