// Private helpers shared by the text readers and writers of core/io (TRC, MOT/STO, CSV).
// Nothing here allocates per cell: lines and cells are string_views into the caller's buffer.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace kt::io_detail {

// Walks the lines of a buffer. A line ends at "\n"; a "\r" just before it (CRLF) is dropped, and
// so is a lone "\r" at the very end. The last line need not end with "\n".
class LineReader {
 public:
  explicit LineReader(std::string_view text) : text_(text) {}

  // Stores the next line (without terminator) and returns true; false at the end of the text.
  bool Next(std::string_view* line);
  // 1-based number of the line last returned by Next (0 before the first call).
  std::int64_t line_number() const { return line_number_; }
  // The text not yet returned by Next.
  std::string_view rest() const { return text_.substr(pos_); }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;
  std::int64_t line_number_ = 0;
};

inline bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

// `s` without leading and trailing blanks (space, tab, CR, VT, FF).
std::string_view Trim(std::string_view s);
// True when the line holds only blanks.
bool IsBlank(std::string_view s);
// ASCII case-insensitive equality.
bool EqualsIgnoreCase(std::string_view a, std::string_view b);

// Parses the whole (trimmed) cell as a double: decimal or scientific notation, optional sign
// (including '+'), "nan"/"inf"/"infinity" in any case. False when anything else is present or
// the cell is empty.
bool ParseDouble(std::string_view cell, double* value);
// What a sample cell (a marker coordinate, residual or signal value) holds under the
// missing-value rule of the text readers (README "Missing values"): an empty cell or NaN in any
// case ("nan", "NaN", "-nan") is a missing sample; "inf"/"infinity" (any sign or case), a number
// that overflows (or underflows to zero) a double, and any other text are errors.
enum class SampleCell { kNumber, kMissing, kInfinite, kOutOfRange, kNotNumber };
// Classifies the (trimmed) cell; *value is the number for kNumber and NaN for kMissing.
SampleCell ParseSampleCell(std::string_view cell, double* value);
// The problem with a cell that ParseSampleCell classified as kInfinite, kOutOfRange or
// kNotNumber, for an error message ("'inf' is infinite (a missing sample is an empty cell or
// nan)").
std::string SampleCellProblem(SampleCell kind, std::string_view cell);

// Parses the whole (trimmed) cell as an unsigned decimal integer (optional '+'). False on
// overflow, an empty cell or any other character.
bool ParseUnsigned(std::string_view cell, std::uint64_t* value);

// Splits `line` at every `delimiter` into `cells` (cleared first; capacity reused). An empty line
// gives one empty cell. Cells are not trimmed.
void SplitOn(std::string_view line, char delimiter, std::vector<std::string_view>* cells);
// Splits `line` into its non-empty blank-separated tokens (cleared first; capacity reused).
void SplitBlanks(std::string_view line, std::vector<std::string_view>* cells);

// `text` without a leading UTF-8 byte order mark.
std::string_view StripBom(std::string_view text);

// Number of non-blank lines in `text`.
std::size_t CountNonBlankLines(std::string_view text);

// Appends `value` formatted like printf("%.<significant_digits>g") (trailing zeros dropped;
// "nan"/"inf"/"-inf" for non-finite values). significant_digits must be in [1, 17]. Finite values
// above 1.79769313486231e308 in magnitude get 17 digits, so that they read back as finite.
void AppendGeneral(std::string* out, double value, int significant_digits);
// Appends `value` formatted like printf("%.<decimals>f"); decimals in [0, 17].
void AppendFixed(std::string* out, double value, int decimals);
// Appends the decimal digits of `value`.
void AppendUnsigned(std::string* out, std::uint64_t value);

// `text` for an error message: at most 40 characters, non-printable bytes as '?', in quotes.
std::string Quote(std::string_view text);

// Throws kt::Error (kUsage) unless 1 <= significant_digits <= 17.
void CheckSignificantDigits(int significant_digits);

}  // namespace kt::io_detail
