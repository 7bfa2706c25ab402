// Generic numeric CSV tables: one header line of column names, then one line of numbers per
// row. Used for plain signal files (first column time in seconds, each other column one
// signal), e.g. by `kinetrace smooth`.
//
//   t,knee_angle,hip_angle
//   0.00,12.5,3.1
//   0.01,12.7,
//
//  * the delimiter is the first of ',', ';' or tab found in the header line outside double
//    quotes (',' when none);
//  * a header cell may be quoted ("...", with "" for a quote); blanks around cells are ignored;
//  * an empty data cell or NaN ("nan", any case or sign) is a missing value: NaN in the table;
//    "inf"/"infinity" (any sign or case) and numbers that overflow a double are errors;
//  * lines may end with CRLF; blank lines are skipped.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/mot.h"

namespace kt {

// Parses the text into a Table (name and header empty, in_degrees unset). Throws kt::Error
// (kBadInput, with file and line) for an empty file, empty or duplicate column names, rows with
// a different number of cells than the header, or cells that are not numbers, are infinite or
// overflow a double (naming the column and its label).
Table ParseCsvTable(std::string_view text, const std::string& file_name_for_errors);
Table ReadCsvTable(const std::string& path);

// Writes the column labels and values with ',' and 15 significant digits; NaN as an empty
// cell ("nan" in a table of one column, where an empty cell would be a blank line). Labels holding
// ',', ';', a tab, a quote or a line break, starting or ending with a blank, or starting with a
// byte order mark, are quoted.
std::string SerializeCsvTable(const Table& table);
void WriteCsvTable(const std::string& path, const Table& table);  // atomic

// A CSV table of text cells (names, ids and numbers mixed), read with the header rules above;
// each row keeps its line number, so that a caller converting cells names the line. Cells are
// trimmed; a data cell is taken as written (no quoting).
struct TextTable {
  std::string file;  // for error messages
  std::vector<std::string> column_labels;
  std::vector<std::vector<std::string>> rows;  // each with column_labels.size() cells
  std::vector<std::int64_t> row_lines;         // 1-based line of each row

  std::size_t num_rows() const { return rows.size(); }
  std::optional<std::size_t> FindColumn(std::string_view label) const;
  // Throws kt::Error (kBadInput naming the file) when there is no such column.
  std::size_t Column(std::string_view label) const;
  const std::string& Text(std::size_t row, std::size_t column) const { return rows[row][column]; }
  // The cell as a decimal integer (optional sign) in [lo, hi]. Throws kt::Error (kBadInput
  // naming the file, line and column) for anything else, an empty cell included.
  std::int64_t Integer(std::size_t row, std::size_t column, std::int64_t lo, std::int64_t hi) const;
  // The cell under the missing-value rule of sample data: NaN for an empty cell or NaN, the
  // number otherwise. Throws kt::Error (kBadInput naming the file, line and column) for infinity,
  // overflow and text.
  double Sample(std::size_t row, std::size_t column) const;
  // kt::Error (kBadInput) at the row's line naming the column: "column 3 (u): <problem>".
  Error CellError(std::size_t row, std::size_t column, const std::string& problem) const;
};

// Throws kt::Error (kBadInput, with file and line) for an empty file, empty or duplicate column
// names and rows with a different number of cells than the header.
TextTable ParseCsvTextTable(std::string_view text, const std::string& file_name_for_errors);
TextTable ReadCsvTextTable(const std::string& path);

}  // namespace kt
