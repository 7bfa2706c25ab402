// kinetrace — the one error type of the library.
//
// Every failure that a caller can act on is reported as a kt::Error. It says what failed
// (message), what kind of failure it is (which decides the command-line exit code), and where:
// the file, and, when known, the byte offset or the 1-based line inside it.
#pragma once

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>

namespace kt {

class Error : public std::runtime_error {
 public:
  enum class Kind {
    kBadInput,  // the input (file content, argument value) is malformed or inconsistent
    kUsage,     // the caller asked for something impossible (wrong option combination, ...)
    kIo,        // the operating system refused (missing file, permission, disk full)
    kInternal,  // a bug or an unexpected state inside kinetrace
  };

  Error(Kind kind, std::string message, std::string file = {},
        std::optional<std::int64_t> byte_offset = std::nullopt,
        std::optional<std::int64_t> line = std::nullopt);

  // Convenience constructors.
  static Error BadInput(std::string file, std::string message);
  static Error BadInputAtByte(std::string file, std::int64_t byte_offset, std::string message);
  static Error BadInputAtLine(std::string file, std::int64_t line, std::string message);
  static Error Io(std::string file, std::string message);
  static Error Usage(std::string message);
  static Error Internal(std::string message);

  Kind kind() const { return kind_; }
  // The bare message, without location.
  const std::string& message() const { return message_; }
  // Empty when the failure is not tied to a file.
  const std::string& file() const { return file_; }
  const std::optional<std::int64_t>& byte_offset() const { return byte_offset_; }
  const std::optional<std::int64_t>& line() const { return line_; }

  // A copy of this error with the file set (when it was not set yet). Used by higher-level
  // readers that parse an in-memory buffer and know the file name only at their level.
  Error WithFile(const std::string& file) const;

  // Exit code used by the command line: 3 bad input, 2 usage, 1 otherwise.
  int exit_code() const;

 private:
  static std::string Format(const std::string& message, const std::string& file,
                            const std::optional<std::int64_t>& byte_offset,
                            const std::optional<std::int64_t>& line);

  Kind kind_;
  std::string message_;
  std::string file_;
  std::optional<std::int64_t> byte_offset_;
  std::optional<std::int64_t> line_;
};

// `value` for a message, like printf("%g"): 6 significant digits, "nan", "inf", "-inf"; the same
// in every locale.
std::string FormatNumber(double value);

}  // namespace kt
