// libFuzzer target for the C3D reader (and, on inputs it accepts, the writer): parse from
// memory; kt::Error is the expected outcome for malformed input, anything else crashes. When
// the input parses, the trial (with its rotations) is written back and must read again with the
// same shape.
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/c3d.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  kt::C3dFile file;
  try {
    file = kt::ParseC3d(std::string_view(reinterpret_cast<const char*>(data), size), "fuzz.c3d");
  } catch (const kt::Error&) {
    return 0;
  }
  // Vary the output format with the input size: every processor × storage gets exercised.
  kt::C3dWriteOptions options;
  options.storage = size % 2 ? kt::C3dStorage::kInt16 : kt::C3dStorage::kFloat;
  options.processor = static_cast<kt::C3dProcessor>(size / 2 % 3);
  std::string written;
  try {
    written = kt::SerializeC3d(file.data, options, &file.parameters, &file.rotations);
  } catch (const kt::Error& e) {
    // Only "cannot be represented" is acceptable from the writer.
    if (e.kind() != kt::Error::Kind::kUsage) std::abort();
    return 0;
  }
  // The writer's output must always be readable by the reader, with the same shape.
  const kt::C3dFile again = kt::ParseC3d(written, "fuzz-rewritten.c3d");
  if (again.data.num_frames() != file.data.num_frames() ||
      again.data.marker_names() != file.data.marker_names() ||
      again.data.analog.num_channels() != file.data.analog.num_channels() ||
      again.data.validity() != file.data.validity() ||
      again.rotations.labels != file.rotations.labels ||
      again.rotations.reliability.size() != file.rotations.reliability.size()) {
    std::abort();
  }
  return 0;
}
