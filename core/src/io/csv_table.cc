#include "kinetrace/core/io/csv_table.h"

#include <charconv>
#include <cmath>
#include <limits>
#include <set>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "text_parse.h"

namespace kt {

using io_detail::LineReader;

namespace {

// The first ',', ';' or tab of the header line outside double quotes; ',' when none.
char DetectDelimiter(std::string_view header) {
  bool quoted = false;
  for (char c : header) {
    if (c == '"') quoted = !quoted;
    if (!quoted && (c == ',' || c == ';' || c == '\t')) return c;
  }
  return ',';
}

// Whether the writer must quote `label` for the reader to get it back: it holds a delimiter the
// reader may detect, a quote or a line break, starts or ends with a blank (cells are trimmed),
// or starts with a UTF-8 byte order mark (stripped at the start of the file).
bool NeedsQuotes(const std::string& label) {
  return label.find_first_of(",;\t\"\r\n") != std::string::npos ||
         (!label.empty() &&
          (io_detail::IsSpace(label.front()) || io_detail::IsSpace(label.back()))) ||
         label.rfind("\xEF\xBB\xBF", 0) == 0;
}

std::string Unquote(std::string_view cell) {
  cell = io_detail::Trim(cell);
  if (cell.size() >= 2 && cell.front() == '"' && cell.back() == '"') {
    std::string out;
    for (std::size_t i = 1; i + 1 < cell.size(); ++i) {
      out.push_back(cell[i]);
      if (cell[i] == '"' && i + 2 < cell.size() && cell[i + 1] == '"') ++i;
    }
    return out;
  }
  return std::string(cell);
}

// Splits a header line at delimiters outside double quotes.
std::vector<std::string> SplitHeaderCells(std::string_view line, char delimiter) {
  std::vector<std::string> cells;
  std::size_t start = 0;
  bool quoted = false;
  for (std::size_t i = 0; i <= line.size(); ++i) {
    if (i < line.size() && line[i] == '"') quoted = !quoted;
    if (i == line.size() || (!quoted && line[i] == delimiter)) {
      cells.push_back(Unquote(line.substr(start, i - start)));
      start = i + 1;
    }
  }
  return cells;
}

// Reads the header line (the first non-blank one) of `lines`: its column labels, checked (none
// empty, no duplicate), and the delimiter. Throws kt::Error (kBadInput) naming `file`.
std::vector<std::string> ReadHeader(LineReader* lines, const std::string& file, char* delimiter) {
  std::string_view line;
  bool have_header = false;
  while (lines->Next(&line)) {
    if (!io_detail::IsBlank(line)) {
      have_header = true;
      break;
    }
  }
  if (!have_header) throw Error::BadInput(file, "empty CSV file: no header line");
  const std::int64_t header_line = lines->line_number();
  *delimiter = DetectDelimiter(line);
  std::vector<std::string> labels = SplitHeaderCells(line, *delimiter);
  std::set<std::string> seen;
  for (const std::string& label : labels) {
    if (label.empty()) throw Error::BadInputAtLine(file, header_line, "empty column name");
    if (!seen.insert(label).second) {
      throw Error::BadInputAtLine(file, header_line,
                                  "duplicate column name " + io_detail::Quote(label));
    }
  }
  return labels;
}

// Throws kt::Error (kBadInput) at `line` of `file` unless a row has `columns` cells.
void CheckRowWidth(const std::string& file, std::int64_t line, std::size_t cells,
                   std::size_t columns) {
  if (cells != columns) {
    throw Error::BadInputAtLine(
        file, line,
        "row has " + std::to_string(cells) + " cells, the header " + std::to_string(columns));
  }
}

}  // namespace

Table ParseCsvTable(std::string_view text, const std::string& file) {
  text = io_detail::StripBom(text);
  LineReader lines(text);
  char delimiter = ',';
  Table table;
  table.column_labels = ReadHeader(&lines, file, &delimiter);
  std::string_view line;
  const std::size_t columns = table.column_labels.size();
  // Rows are at most the non-blank lines left; count them once so the matrix is allocated once.
  const std::size_t max_rows = io_detail::CountNonBlankLines(lines.rest());
  table.values.resize(static_cast<Eigen::Index>(max_rows), static_cast<Eigen::Index>(columns));
  std::vector<std::string_view> cells;
  Eigen::Index row = 0;
  while (lines.Next(&line)) {
    if (io_detail::IsBlank(line)) continue;
    io_detail::SplitOn(line, delimiter, &cells);
    CheckRowWidth(file, lines.line_number(), cells.size(), columns);
    for (std::size_t c = 0; c < columns; ++c) {
      double v;
      const io_detail::SampleCell kind = io_detail::ParseSampleCell(cells[c], &v);
      if (kind != io_detail::SampleCell::kNumber && kind != io_detail::SampleCell::kMissing) {
        throw Error::BadInputAtLine(file, lines.line_number(),
                                    "column " + std::to_string(c + 1) + " (" +
                                        table.column_labels[c] +
                                        "): " + io_detail::SampleCellProblem(kind, cells[c]));
      }
      table.values(row, static_cast<Eigen::Index>(c)) = v;
    }
    ++row;
  }
  table.values.conservativeResize(row, static_cast<Eigen::Index>(columns));
  return table;
}

Table ReadCsvTable(const std::string& path) { return ParseCsvTable(ReadFileToString(path), path); }

std::string SerializeCsvTable(const Table& table) {
  std::string out;
  for (std::size_t c = 0; c < table.column_labels.size(); ++c) {
    const std::string& label = table.column_labels[c];
    if (c) out.push_back(',');
    if (NeedsQuotes(label)) {
      out.push_back('"');
      for (char ch : label) {
        if (ch == '"') out.push_back('"');
        out.push_back(ch);
      }
      out.push_back('"');
    } else {
      out += label;
    }
  }
  out.push_back('\n');
  for (Eigen::Index r = 0; r < table.values.rows(); ++r) {
    for (Eigen::Index c = 0; c < table.values.cols(); ++c) {
      if (c) out.push_back(',');
      const double v = table.values(r, c);
      if (!std::isnan(v)) {
        io_detail::AppendGeneral(&out, v, 15);
      } else if (table.values.cols() == 1) {
        out += "nan";  // an empty cell would make a blank line, which the reader skips
      }
    }
    out.push_back('\n');
  }
  return out;
}

void WriteCsvTable(const std::string& path, const Table& table) {
  if (static_cast<std::size_t>(table.values.cols()) != table.column_labels.size()) {
    throw Error::Internal("CSV table: " + std::to_string(table.values.cols()) +
                          " value columns but " + std::to_string(table.column_labels.size()) +
                          " labels");
  }
  WriteFileAtomically(path, SerializeCsvTable(table));
}

TextTable ParseCsvTextTable(std::string_view text, const std::string& file) {
  text = io_detail::StripBom(text);
  LineReader lines(text);
  char delimiter = ',';
  TextTable table;
  table.file = file;
  table.column_labels = ReadHeader(&lines, file, &delimiter);
  std::string_view line;
  std::vector<std::string_view> cells;
  while (lines.Next(&line)) {
    if (io_detail::IsBlank(line)) continue;
    io_detail::SplitOn(line, delimiter, &cells);
    CheckRowWidth(file, lines.line_number(), cells.size(), table.column_labels.size());
    std::vector<std::string>& row = table.rows.emplace_back();
    row.reserve(cells.size());
    for (std::string_view cell : cells) row.emplace_back(io_detail::Trim(cell));
    table.row_lines.push_back(lines.line_number());
  }
  return table;
}

TextTable ReadCsvTextTable(const std::string& path) {
  return ParseCsvTextTable(ReadFileToString(path), path);
}

std::optional<std::size_t> TextTable::FindColumn(std::string_view label) const {
  for (std::size_t c = 0; c < column_labels.size(); ++c) {
    if (column_labels[c] == label) return c;
  }
  return std::nullopt;
}

std::size_t TextTable::Column(std::string_view label) const {
  if (const std::optional<std::size_t> c = FindColumn(label)) return *c;
  throw Error::BadInput(file, "no column " + io_detail::Quote(label));
}

Error TextTable::CellError(std::size_t row, std::size_t column, const std::string& problem) const {
  return Error::BadInputAtLine(
      file, row_lines[row],
      "column " + std::to_string(column + 1) + " (" + column_labels[column] + "): " + problem);
}

std::int64_t TextTable::Integer(std::size_t row, std::size_t column, std::int64_t lo,
                                std::int64_t hi) const {
  std::string_view cell = rows[row][column];
  if (cell.size() > 1 && cell[0] == '+' && cell[1] != '-') cell.remove_prefix(1);
  std::int64_t value = 0;
  const auto [end, ec] = std::from_chars(cell.data(), cell.data() + cell.size(), value);
  if (ec != std::errc() || end != cell.data() + cell.size() || value < lo || value > hi) {
    throw CellError(row, column,
                    io_detail::Quote(rows[row][column]) + " is not an integer in [" +
                        std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return value;
}

double TextTable::Sample(std::size_t row, std::size_t column) const {
  double v = 0.0;
  const io_detail::SampleCell kind = io_detail::ParseSampleCell(rows[row][column], &v);
  if (kind != io_detail::SampleCell::kNumber && kind != io_detail::SampleCell::kMissing) {
    throw CellError(row, column, io_detail::SampleCellProblem(kind, rows[row][column]));
  }
  return v;
}

}  // namespace kt
