// MOT / STO (OpenSim motion and storage tables): a generic time-series table, reader and writer.
//
// Both header styles are read (see formats.md "MOT / STO"):
//
//   OpenSim 4:                  SIMM / OpenSim 2.x (e.g. std_subject01_walk1_ik.mot):
//   Coordinates                 first trial
//   version=1                   nRows=73
//   nRows=73                    nColumns=24
//   nColumns=24                 # SIMM Motion File Header:
//   inDegrees=yes               name first trial
//   endheader                   datacolumns 24
//   time<TAB>pelvis_tilt...     datarows 73
//   0.4<TAB>-3.92...            range 0.400000 1.600000
//                               endheader
//                               time<TAB>pelvis_tilt...
//
// Parsing: header lines up to the first line that reads "endheader" (blanks and trailing tabs
// ignored). The first line is the table name unless it is a key=value line. "key=value" lines
// are kept in `header` in order; "nRows"/"nColumns" (case-insensitive) and the SIMM lines
// "datarows N"/"datacolumns N" are checked against the data; "inDegrees" must be yes/no (also
// true/false); other lines (comments, "range ...", "Units are S.I. units ...") are skipped.
// Then one label line (tab-separated when it holds a tab, else whitespace-separated; trailing
// empty cells dropped), then rows of whitespace-separated numbers, each with exactly one number
// per label. NaN ("nan", any case or sign) is read as NaN (kinetrace writes it for coordinates
// no marker determines); "inf"/"infinity" (any sign or case) and numbers that overflow a double
// are errors naming the line, column and label. Blank lines are skipped. nColumns counts the
// time column.
// Line endings LF or CRLF.
//
// Errors: malformed input throws kt::Error (kBadInput) naming the file and the 1-based line
// (no endheader, count mismatches, non-numeric cells, empty input); unreadable files kIo.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace kt {

// A generic table of numbers with labelled columns; the first column is usually "time" (s).
struct Table {
  std::string name;  // first header line ("Coordinates"); may be empty
  // The key=value header lines in file order (version, nRows, nColumns, inDegrees, ...), keys and
  // values trimmed. Informational: SerializeMot recomputes nRows/nColumns and uses in_degrees.
  std::vector<std::pair<std::string, std::string>> header;
  std::vector<std::string> column_labels;  // including "time"
  Eigen::MatrixXd values;                  // rows × column_labels.size()
  std::optional<bool> in_degrees;          // inDegrees=yes/no when present

  std::size_t num_rows() const { return static_cast<std::size_t>(values.rows()); }
  std::size_t num_columns() const { return column_labels.size(); }

  // Index of the first column with exactly this label.
  std::optional<std::size_t> FindColumn(std::string_view label) const;
  // Same, but throws kt::Error (kBadInput, naming the table) when there is no such column.
  std::size_t column(std::string_view label) const;
  // The value of the first header pair with this key (case-insensitive), if any.
  std::optional<std::string> HeaderValue(std::string_view key) const;
};

// Parses MOT/STO text held in memory. `file_name_for_errors` only labels error messages.
Table ParseMot(std::string_view text, const std::string& file_name_for_errors);

// Reads and parses the .mot/.sto file at `path`.
Table ReadMot(const std::string& path);

struct MotWriteOptions {
  // Significant digits of every value (1..17), as %.<n>g with trailing zeros dropped.
  // 15 keeps write → read exact to ≤ 5e-15 relative; 17 is bit-exact.
  int significant_digits = 15;
};

// OpenSim 4 style text: the name line ("table" when empty), "version=<v>" (the header's version,
// default 1), "nRows=<rows>", "nColumns=<columns>", "inDegrees=yes|no" when in_degrees is set,
// then the other header pairs in order as "key=value", "endheader", the tab-separated labels,
// and one tab-separated row per table row. Lines end with "\n". Throws kt::Error (kUsage) when
// values.cols() != column_labels.size(), when a label is empty or holds whitespace, when the name
// or a header key/value holds a line break, or when significant_digits is out of range.
std::string SerializeMot(const Table& table, const MotWriteOptions& options = {});

// Writes SerializeMot(table, options) to `path` atomically (WriteFileAtomically).
void WriteMot(const std::string& path, const Table& table, const MotWriteOptions& options = {});

}  // namespace kt
