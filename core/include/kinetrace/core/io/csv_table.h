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

#include <string>
#include <string_view>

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

}  // namespace kt
