#include "kinetrace/core/io/mot.h"

#include <cstdint>
#include <string>
#include <utility>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "text_parse.h"

namespace kt {

namespace {

using io_detail::EqualsIgnoreCase;
using io_detail::IsBlank;
using io_detail::IsSpace;
using io_detail::LineReader;
using io_detail::ParseDouble;
using io_detail::ParseUnsigned;
using io_detail::Quote;
using io_detail::Trim;

// A count announced by the header, and where.
struct DeclaredCount {
  std::uint64_t value = 0;
  std::int64_t line = 0;
  const char* what = "";
};

std::uint64_t ParseCount(std::string_view text, const std::string& file, std::int64_t line,
                         std::string_view key) {
  std::uint64_t value = 0;
  if (!ParseUnsigned(text, &value)) {
    throw Error::BadInputAtLine(file, line,
                                std::string(key) + " " + Quote(text) + " is not a whole number");
  }
  return value;
}

// Parses the data rows in `lines` into `values` (R × C, preallocated) when `store`, else only
// checks them. Throws at the first malformed row.
void ParseRows(LineReader lines, const std::vector<std::string>* labels, const std::string& file,
               bool store, Eigen::MatrixXd* values) {
  std::string_view line;
  std::size_t row = 0;
  const std::size_t num_rows = store ? static_cast<std::size_t>(values->rows()) : 0;
  double* out = store ? values->data() : nullptr;
  const std::size_t num_columns = labels->size();
  while (lines.Next(&line)) {
    if (IsBlank(line)) continue;
    std::size_t column = 0;
    std::size_t i = 0;
    const std::size_t n = line.size();
    while (true) {
      while (i < n && IsSpace(line[i])) ++i;
      if (i == n) break;
      const std::size_t start = i;
      while (i < n && !IsSpace(line[i])) ++i;
      if (column == num_columns) {
        throw Error::BadInputAtLine(file, lines.line_number(),
                                    "the row has more than the " + std::to_string(num_columns) +
                                        " values of the label line");
      }
      const std::string_view token = line.substr(start, i - start);
      double value;
      io_detail::SampleCell kind = io_detail::ParseSampleCell(token, &value);
      // NaN is a value here (kinetrace writes it for coordinates no marker determines).
      if (kind == io_detail::SampleCell::kMissing) kind = io_detail::SampleCell::kNumber;
      if (kind != io_detail::SampleCell::kNumber) {
        throw Error::BadInputAtLine(file, lines.line_number(),
                                    "column " + std::to_string(column + 1) + " (" +
                                        (*labels)[column] +
                                        "): " + io_detail::SampleCellProblem(kind, token));
      }
      if (store) out[column * num_rows + row] = value;
      ++column;
    }
    if (column != num_columns) {
      throw Error::BadInputAtLine(file, lines.line_number(),
                                  "the row has " + std::to_string(column) +
                                      " values; the label "
                                      "line has " +
                                      std::to_string(num_columns) + " columns");
    }
    ++row;
  }
}

// Reads the header up to 'endheader' into *table_out and the declared counts; returns its line.
std::int64_t ParseMotHeader(LineReader* lines_io, const std::string& file, Table* table_out,
                            std::vector<DeclaredCount>* row_counts_out,
                            std::vector<DeclaredCount>* column_counts_out) {
  LineReader& lines = *lines_io;
  Table& table = *table_out;
  std::vector<DeclaredCount>& row_counts = *row_counts_out;
  std::vector<DeclaredCount>& column_counts = *column_counts_out;
  std::vector<std::string_view> tokens;
  std::string_view line;
  bool found_end = false;
  bool first = true;
  bool any_text = false;
  while (lines.Next(&line)) {
    const std::string_view trimmed = Trim(line);
    any_text = any_text || !trimmed.empty();
    if (EqualsIgnoreCase(trimmed, "endheader")) {
      found_end = true;
      break;
    }
    const std::size_t eq = trimmed.find('=');
    if (first) {
      first = false;
      if (eq == std::string_view::npos) {
        table.name = std::string(trimmed);
        continue;
      }
    }
    if (trimmed.empty()) continue;
    const std::int64_t at = lines.line_number();
    if (eq != std::string_view::npos) {
      const std::string_view key = Trim(trimmed.substr(0, eq));
      const std::string_view value = Trim(trimmed.substr(eq + 1));
      if (key.empty()) continue;
      table.header.emplace_back(std::string(key), std::string(value));
      if (EqualsIgnoreCase(key, "nRows")) {
        row_counts.push_back({ParseCount(value, file, at, key), at, "nRows"});
      } else if (EqualsIgnoreCase(key, "nColumns")) {
        column_counts.push_back({ParseCount(value, file, at, key), at, "nColumns"});
      } else if (EqualsIgnoreCase(key, "inDegrees")) {
        if (EqualsIgnoreCase(value, "yes") || EqualsIgnoreCase(value, "true")) {
          table.in_degrees = true;
        } else if (EqualsIgnoreCase(value, "no") || EqualsIgnoreCase(value, "false")) {
          table.in_degrees = false;
        } else {
          throw Error::BadInputAtLine(file, at, "inDegrees must be yes or no, got " + Quote(value));
        }
      }
      continue;
    }
    // SIMM-style "datarows N" / "datacolumns N"; every other line is a comment.
    io_detail::SplitBlanks(trimmed, &tokens);
    if (tokens.size() == 2 && EqualsIgnoreCase(tokens[0], "datarows")) {
      row_counts.push_back({ParseCount(tokens[1], file, at, tokens[0]), at, "datarows"});
    } else if (tokens.size() == 2 && EqualsIgnoreCase(tokens[0], "datacolumns")) {
      column_counts.push_back({ParseCount(tokens[1], file, at, tokens[0]), at, "datacolumns"});
    }
  }
  if (!any_text) throw Error::BadInputAtLine(file, 1, "empty MOT/STO file");
  if (!found_end) {
    throw Error::BadInputAtLine(file, lines.line_number(),
                                "no 'endheader' line: reached the end of the file while reading "
                                "the MOT/STO header");
  }
  return lines.line_number();
}

// Reads the column label line after endheader into table_out->column_labels; returns its line.
std::int64_t ParseLabelLine(LineReader* lines_io, std::int64_t endheader_line,
                            const std::string& file, Table* table_out) {
  LineReader& lines = *lines_io;
  Table& table = *table_out;
  std::vector<std::string_view> tokens;
  std::string_view line;
  // The column label line: the first non-blank line after endheader.
  bool have_labels = false;
  while (lines.Next(&line)) {
    if (!IsBlank(line)) {
      have_labels = true;
      break;
    }
  }
  if (!have_labels) {
    throw Error::BadInputAtLine(file, endheader_line + 1, "no column label line after 'endheader'");
  }
  const std::int64_t label_line = lines.line_number();
  if (line.find('\t') != std::string_view::npos) {
    io_detail::SplitOn(line, '\t', &tokens);
    while (!tokens.empty() && Trim(tokens.back()).empty()) tokens.pop_back();
    for (std::size_t i = 0; i < tokens.size(); ++i) {
      tokens[i] = Trim(tokens[i]);
      if (tokens[i].empty()) {
        throw Error::BadInputAtLine(file, label_line,
                                    "column " + std::to_string(i + 1) + " has an empty label");
      }
    }
  } else {
    io_detail::SplitBlanks(line, &tokens);
  }
  table.column_labels.reserve(tokens.size());
  for (std::string_view label : tokens) table.column_labels.emplace_back(label);
  return label_line;
}

// Throws unless every declared column count equals num_columns.
void CheckColumnCounts(const std::vector<DeclaredCount>& column_counts, std::size_t num_columns,
                       std::int64_t label_line, const std::string& file) {
  for (const DeclaredCount& count : column_counts) {
    if (count.value != num_columns) {
      throw Error::BadInputAtLine(file, count.line,
                                  std::string(count.what) + " is " + std::to_string(count.value) +
                                      " but the label line (line " + std::to_string(label_line) +
                                      ") has " + std::to_string(num_columns) + " columns");
    }
  }
}

// Checks the declared row counts and parses the data rows of `lines` into table_out->values.
void ParseDataSection(const LineReader& lines, const std::vector<DeclaredCount>& row_counts,
                      std::size_t num_columns, std::int64_t label_line, const std::string& file,
                      Table* table_out) {
  Table& table = *table_out;
  const std::string_view data_text = lines.rest();
  const std::size_t num_rows = io_detail::CountNonBlankLines(data_text);
  for (const DeclaredCount& count : row_counts) {
    if (count.value != num_rows) {
      throw Error::BadInputAtLine(file, count.line,
                                  std::string(count.what) + " is " + std::to_string(count.value) +
                                      " but the file has " + std::to_string(num_rows) +
                                      " data rows");
    }
  }
  // Every value takes at least one character and one separator: a table larger than that cannot
  // be in the text, so some row is short — find it without allocating.
  if (static_cast<double>(num_rows) * static_cast<double>(num_columns) * 2.0 >
      static_cast<double>(data_text.size()) + 1.0) {
    ParseRows(lines, &table.column_labels, file, /*store=*/false, nullptr);
    throw Error::BadInputAtLine(file, label_line, "the data rows are shorter than the label line");
  }
  table.values.resize(static_cast<Eigen::Index>(num_rows), static_cast<Eigen::Index>(num_columns));
  ParseRows(lines, &table.column_labels, file, /*store=*/true, &table.values);
}

}  // namespace

std::optional<std::size_t> Table::FindColumn(std::string_view label) const {
  for (std::size_t i = 0; i < column_labels.size(); ++i) {
    if (column_labels[i] == label) return i;
  }
  return std::nullopt;
}

std::size_t Table::column(std::string_view label) const {
  const std::optional<std::size_t> index = FindColumn(label);
  if (!index) {
    throw Error::BadInput(name, "the table has no column '" + std::string(label) + "'");
  }
  return *index;
}

std::optional<std::string> Table::HeaderValue(std::string_view key) const {
  for (const auto& [k, v] : header) {
    if (EqualsIgnoreCase(k, key)) return v;
  }
  return std::nullopt;
}

Table ParseMot(std::string_view text, const std::string& file) {
  LineReader lines(io_detail::StripBom(text));
  Table table;
  std::vector<DeclaredCount> row_counts;
  std::vector<DeclaredCount> column_counts;
  const std::int64_t endheader_line =
      ParseMotHeader(&lines, file, &table, &row_counts, &column_counts);
  const std::int64_t label_line = ParseLabelLine(&lines, endheader_line, file, &table);
  const std::size_t num_columns = table.column_labels.size();
  CheckColumnCounts(column_counts, num_columns, label_line, file);
  ParseDataSection(lines, row_counts, num_columns, label_line, file, &table);
  return table;
}

Table ReadMot(const std::string& path) { return ParseMot(ReadFileToString(path), path); }

std::string SerializeMot(const Table& table, const MotWriteOptions& options) {
  io_detail::CheckSignificantDigits(options.significant_digits);
  const std::size_t num_columns = table.column_labels.size();
  if (static_cast<std::size_t>(table.values.cols()) != num_columns) {
    throw Error::Usage("the table has " + std::to_string(num_columns) + " labels but " +
                       std::to_string(table.values.cols()) + " value columns");
  }
  for (const std::string& label : table.column_labels) {
    bool bad = label.empty();
    for (char c : label) bad = bad || IsSpace(c) || c == '\n';
    if (bad) {
      throw Error::Usage("cannot write column label " + Quote(label) +
                         " to a MOT/STO file: it is empty or holds a blank");
    }
  }
  auto check_text = [](const std::string& s, const char* what) {
    if (s.find_first_of("\r\n") != std::string::npos) {
      throw Error::Usage(std::string("the MOT/STO ") + what + " must not contain a line break");
    }
  };
  check_text(table.name, "name");
  for (const auto& [key, value] : table.header) {
    check_text(key, "header key");
    check_text(value, "header value");
    if (key.find('=') != std::string::npos) {
      throw Error::Usage("the MOT/STO header key " + Quote(key) + " must not contain '='");
    }
  }
  if (EqualsIgnoreCase(Trim(table.name), "endheader") ||
      table.name.find('=') != std::string::npos) {
    throw Error::Usage("the MOT/STO name " + Quote(table.name) + " would not read back as a name");
  }

  const std::size_t num_rows = table.num_rows();
  std::string out;
  out.reserve(256 + 16 * num_columns +
              num_rows * num_columns * static_cast<std::size_t>(options.significant_digits + 7));
  out += Trim(table.name).empty() ? std::string("table") : table.name;
  out += "\nversion=";
  const std::optional<std::string> version = table.HeaderValue("version");
  out += version && !version->empty() ? *version : std::string("1");
  out += "\nnRows=";
  io_detail::AppendUnsigned(&out, num_rows);
  out += "\nnColumns=";
  io_detail::AppendUnsigned(&out, num_columns);
  out += '\n';
  if (table.in_degrees) out += *table.in_degrees ? "inDegrees=yes\n" : "inDegrees=no\n";
  for (const auto& [key, value] : table.header) {
    if (Trim(key).empty() || EqualsIgnoreCase(key, "version") || EqualsIgnoreCase(key, "nRows") ||
        EqualsIgnoreCase(key, "nColumns") || EqualsIgnoreCase(key, "inDegrees")) {
      continue;
    }
    out += key;
    out += '=';
    out += value;
    out += '\n';
  }
  out += "endheader\n";
  for (std::size_t c = 0; c < num_columns; ++c) {
    if (c > 0) out += '\t';
    out += table.column_labels[c];
  }
  out += '\n';
  for (std::size_t r = 0; r < num_rows; ++r) {
    for (std::size_t c = 0; c < num_columns; ++c) {
      if (c > 0) out += '\t';
      io_detail::AppendGeneral(
          &out, table.values(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)),
          options.significant_digits);
    }
    out += '\n';
  }
  return out;
}

void WriteMot(const std::string& path, const Table& table, const MotWriteOptions& options) {
  WriteFileAtomically(path, SerializeMot(table, options));
}

}  // namespace kt
