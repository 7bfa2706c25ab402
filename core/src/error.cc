#include "kinetrace/core/error.h"

#include <charconv>
#include <utility>

namespace kt {

Error::Error(Kind kind, std::string message, std::string file,
             std::optional<std::int64_t> byte_offset, std::optional<std::int64_t> line)
    : std::runtime_error(Format(message, file, byte_offset, line)),
      kind_(kind),
      message_(std::move(message)),
      file_(std::move(file)),
      byte_offset_(byte_offset),
      line_(line) {}

Error Error::BadInput(std::string file, std::string message) {
  return Error(Kind::kBadInput, std::move(message), std::move(file));
}

Error Error::BadInputAtByte(std::string file, std::int64_t byte_offset, std::string message) {
  return Error(Kind::kBadInput, std::move(message), std::move(file), byte_offset);
}

Error Error::BadInputAtLine(std::string file, std::int64_t line, std::string message) {
  return Error(Kind::kBadInput, std::move(message), std::move(file), std::nullopt, line);
}

Error Error::Io(std::string file, std::string message) {
  return Error(Kind::kIo, std::move(message), std::move(file));
}

Error Error::Usage(std::string message) { return Error(Kind::kUsage, std::move(message)); }

Error Error::Internal(std::string message) { return Error(Kind::kInternal, std::move(message)); }

Error Error::WithFile(const std::string& file) const {
  if (!file_.empty()) return *this;
  return Error(kind_, message_, file, byte_offset_, line_);
}

int Error::exit_code() const {
  switch (kind_) {
    case Kind::kBadInput:
      return 3;
    case Kind::kUsage:
      return 2;
    case Kind::kIo:
    case Kind::kInternal:
      break;
  }
  return 1;
}

std::string Error::Format(const std::string& message, const std::string& file,
                          const std::optional<std::int64_t>& byte_offset,
                          const std::optional<std::int64_t>& line) {
  std::string out;
  if (!file.empty()) {
    out += file;
    if (line) out.append(":").append(std::to_string(*line));
    if (byte_offset) out.append(" (byte ").append(std::to_string(*byte_offset)).append(")");
    out += ": ";
  } else if (byte_offset) {
    out.append("byte ").append(std::to_string(*byte_offset)).append(": ");
  } else if (line) {
    out.append("line ").append(std::to_string(*line)).append(": ");
  }
  out += message;
  return out;
}

std::string FormatNumber(double value) {
  char buffer[32];
  const auto result =
      std::to_chars(buffer, buffer + sizeof(buffer), value, std::chars_format::general, 6);
  return std::string(buffer, result.ptr);
}

}  // namespace kt
