// Fuzzes the session TOML reader and its writer on whatever it accepts.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "kinetrace/core/error.h"
#include "kinetrace/core/session.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const kt::Session s = kt::ParseSessionToml(text, "/fuzz/session.toml");
    (void)kt::ParseSessionToml(kt::SerializeSessionToml(s, "/fuzz"), "/fuzz/session.toml");
  } catch (const kt::Error&) {
    // Malformed input: expected.
  }
  return 0;
}
