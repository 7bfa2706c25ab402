#include "text_parse.h"

#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>
#include <system_error>

#include "kinetrace/core/error.h"

namespace kt::io_detail {

bool LineReader::Next(std::string_view* line) {
  if (pos_ >= text_.size()) return false;
  const char* begin = text_.data() + pos_;
  const std::size_t remaining = text_.size() - pos_;
  const void* nl = std::memchr(begin, '\n', remaining);
  std::size_t length;
  if (nl != nullptr) {
    length = static_cast<std::size_t>(static_cast<const char*>(nl) - begin);
    pos_ += length + 1;
  } else {
    length = remaining;
    pos_ = text_.size();
  }
  if (length > 0 && begin[length - 1] == '\r') --length;
  *line = std::string_view(begin, length);
  ++line_number_;
  return true;
}

std::string_view Trim(std::string_view s) {
  std::size_t b = 0;
  std::size_t e = s.size();
  while (b < e && IsSpace(s[b])) ++b;
  while (e > b && IsSpace(s[e - 1])) --e;
  return s.substr(b, e - b);
}

bool IsBlank(std::string_view s) {
  for (char c : s) {
    if (!IsSpace(c)) return false;
  }
  return true;
}

namespace {
char Lower(char c) { return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c; }
}  // namespace

bool EqualsIgnoreCase(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (Lower(a[i]) != Lower(b[i])) return false;
  }
  return true;
}

bool ParseDouble(std::string_view cell, double* value) {
  cell = Trim(cell);
  if (cell.empty()) return false;
  const char* first = cell.data();
  const char* last = cell.data() + cell.size();
  // std::from_chars rejects a leading '+'; accept it unless another sign follows.
  if (*first == '+') {
    ++first;
    if (first == last || *first == '-' || *first == '+') return false;
  }
  const auto result = std::from_chars(first, last, *value, std::chars_format::general);
  // Out-of-range values (1e999) are rejected: no finite double represents them faithfully.
  return result.ec == std::errc() && result.ptr == last;
}

SampleCell ParseSampleCell(std::string_view cell, double* value) {
  cell = Trim(cell);
  *value = std::numeric_limits<double>::quiet_NaN();
  if (cell.empty()) return SampleCell::kMissing;
  const char* first = cell.data();
  const char* last = cell.data() + cell.size();
  if (*first == '+') {
    ++first;
    if (first == last || *first == '-' || *first == '+') return SampleCell::kNotNumber;
  }
  double parsed = 0.0;
  const auto result = std::from_chars(first, last, parsed, std::chars_format::general);
  if (result.ptr != last) return SampleCell::kNotNumber;
  if (result.ec == std::errc::result_out_of_range) return SampleCell::kOutOfRange;
  if (result.ec != std::errc()) return SampleCell::kNotNumber;
  if (std::isnan(parsed)) return SampleCell::kMissing;
  if (std::isinf(parsed)) return SampleCell::kInfinite;
  *value = parsed;
  return SampleCell::kNumber;
}

std::string SampleCellProblem(SampleCell kind, std::string_view cell) {
  const std::string quoted = Quote(Trim(cell));
  switch (kind) {
    case SampleCell::kInfinite:
      return quoted + " is infinite (a missing sample is an empty cell or nan)";
    case SampleCell::kOutOfRange:
      return quoted + " is outside the range of a double";
    default:
      return quoted + " is not a number";
  }
}

bool ParseUnsigned(std::string_view cell, std::uint64_t* value) {
  cell = Trim(cell);
  if (cell.empty()) return false;
  const char* first = cell.data();
  const char* last = cell.data() + cell.size();
  if (*first == '+') ++first;
  if (first == last || *first == '-') return false;
  const auto result = std::from_chars(first, last, *value, 10);
  return result.ec == std::errc() && result.ptr == last;
}

void SplitOn(std::string_view line, char delimiter, std::vector<std::string_view>* cells) {
  cells->clear();
  std::size_t start = 0;
  while (true) {
    const void* hit = std::memchr(line.data() + start, delimiter, line.size() - start);
    if (hit == nullptr) {
      cells->push_back(line.substr(start));
      return;
    }
    const std::size_t at = static_cast<std::size_t>(static_cast<const char*>(hit) - line.data());
    cells->push_back(line.substr(start, at - start));
    start = at + 1;
  }
}

void SplitBlanks(std::string_view line, std::vector<std::string_view>* cells) {
  cells->clear();
  std::size_t i = 0;
  const std::size_t n = line.size();
  while (i < n) {
    while (i < n && IsSpace(line[i])) ++i;
    if (i == n) break;
    const std::size_t start = i;
    while (i < n && !IsSpace(line[i])) ++i;
    cells->push_back(line.substr(start, i - start));
  }
}

std::string_view StripBom(std::string_view text) {
  if (text.size() >= 3 && text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);
  return text;
}

std::size_t CountNonBlankLines(std::string_view text) {
  LineReader lines(text);
  std::string_view line;
  std::size_t count = 0;
  while (lines.Next(&line)) {
    if (!IsBlank(line)) ++count;
  }
  return count;
}

void AppendGeneral(std::string* out, double value, int significant_digits) {
  // Near the largest double, fewer than 17 digits may round beyond it (1.79769313486232e308 at
  // 15) and would not read back.
  if (std::fabs(value) > 1.79769313486231e308) significant_digits = 17;
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value,
                                    std::chars_format::general, significant_digits);
  out->append(buffer, result.ptr);
}

void AppendFixed(std::string* out, double value, int decimals) {
  // A finite double printed with ≤ 17 decimals needs at most 309 + 1 + 17 + sign characters.
  char buffer[400];
  const auto result =
      std::to_chars(buffer, buffer + sizeof(buffer), value, std::chars_format::fixed, decimals);
  if (result.ec != std::errc()) throw Error::Internal("fixed-point formatting overflowed");
  out->append(buffer, result.ptr);
}

void AppendUnsigned(std::string* out, std::uint64_t value) {
  char buffer[24];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  out->append(buffer, result.ptr);
}

std::string Quote(std::string_view text) {
  std::string out = "'";
  const std::size_t n = text.size() < 40 ? text.size() : 40;
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    out.push_back(c >= 0x20 && c < 0x7f ? static_cast<char>(c) : '?');
  }
  if (text.size() > n) out += "...";
  out += "'";
  return out;
}

void CheckSignificantDigits(int significant_digits) {
  if (significant_digits < 1 || significant_digits > 17) {
    throw Error::Usage("significant digits must be in [1, 17], got " +
                       std::to_string(significant_digits));
  }
}

}  // namespace kt::io_detail
