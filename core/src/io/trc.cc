#include "kinetrace/core/io/trc.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <limits>
#include <utility>
#include <vector>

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

// Successive tab-separated cells of one line, without allocation.
class CellCursor {
 public:
  explicit CellCursor(std::string_view line) : line_(line) {}
  // False when the line has no more cells. A line "a\t" has two cells: "a" and "".
  bool Next(std::string_view* cell) {
    if (done_) return false;
    const void* tab = std::memchr(line_.data() + pos_, '\t', line_.size() - pos_);
    if (tab == nullptr) {
      *cell = line_.substr(pos_);
      done_ = true;
    } else {
      const std::size_t at = static_cast<std::size_t>(static_cast<const char*>(tab) - line_.data());
      *cell = line_.substr(pos_, at - pos_);
      pos_ = at + 1;
    }
    ++index_;
    return true;
  }
  // 1-based index of the cell last returned.
  std::size_t index() const { return index_; }

 private:
  std::string_view line_;
  std::size_t pos_ = 0;
  std::size_t index_ = 0;
  bool done_ = false;
};

// Parses a coordinate cell (x, y or z of `marker` by `axis` 0–2) at the 1-based `column`.
// Returns false for "missing" (empty or NaN); throws for an infinite value, one that overflows a
// double, or text that is not a number.
bool ParseCoordinate(std::string_view cell, const std::string& file, std::int64_t line,
                     std::size_t column, const std::string& marker, int axis, double* value) {
  const io_detail::SampleCell kind = io_detail::ParseSampleCell(cell, value);
  if (kind == io_detail::SampleCell::kNumber) return true;
  if (kind == io_detail::SampleCell::kMissing) return false;
  throw Error::BadInputAtLine(file, line,
                              "column " + std::to_string(column) + " (" + marker + " " +
                                  "XYZ"[axis] + "): " + io_detail::SampleCellProblem(kind, cell));
}

struct TrcHeader {
  double data_rate = 0.0;
  std::uint64_t num_frames = 0;
  std::uint64_t num_markers = 0;
  LengthUnit unit = LengthUnit::kMetre;
  std::vector<std::string> names;
};

// Reads lines 1–4 (and checks them). Leaves `lines` after the label line.
TrcHeader ParseHeader(LineReader* lines, const std::string& file) {
  std::string_view line;
  std::vector<std::string_view> cells;
  if (!lines->Next(&line) || IsBlank(line)) {
    throw Error::BadInputAtLine(file, 1, "empty TRC file: expected a 'PathFileType' line");
  }
  io_detail::SplitBlanks(line, &cells);
  if (cells.front() != "PathFileType") {
    throw Error::BadInputAtLine(file, 1,
                                "not a TRC file: the first line starts with " +
                                    Quote(cells.front()) + ", expected 'PathFileType'");
  }

  if (!lines->Next(&line)) {
    throw Error::BadInputAtLine(file, 2, "truncated TRC header: missing the DataRate... key line");
  }
  std::vector<std::string_view> keys;
  io_detail::SplitBlanks(line, &keys);
  if (!lines->Next(&line)) {
    throw Error::BadInputAtLine(file, 3, "truncated TRC header: missing the header values line");
  }
  std::vector<std::string_view> values;
  io_detail::SplitBlanks(line, &values);
  if (keys.size() != values.size()) {
    throw Error::BadInputAtLine(file, 3,
                                "the header has " + std::to_string(keys.size()) +
                                    " keys on line 2 but " + std::to_string(values.size()) +
                                    " values on line 3");
  }
  auto value_of = [&](std::string_view key) -> std::string_view {
    for (std::size_t i = 0; i < keys.size(); ++i) {
      if (EqualsIgnoreCase(keys[i], key)) return values[i];
    }
    throw Error::BadInputAtLine(file, 2, "the TRC header has no '" + std::string(key) + "' key");
  };

  TrcHeader header;
  const std::string_view rate_text = value_of("DataRate");
  if (!ParseDouble(rate_text, &header.data_rate) || !std::isfinite(header.data_rate) ||
      header.data_rate < 0.0) {
    throw Error::BadInputAtLine(file, 3, "DataRate " + Quote(rate_text) + " is not a number >= 0");
  }
  const std::string_view frames_text = value_of("NumFrames");
  if (!ParseUnsigned(frames_text, &header.num_frames)) {
    throw Error::BadInputAtLine(file, 3,
                                "NumFrames " + Quote(frames_text) + " is not a whole number");
  }
  const std::string_view markers_text = value_of("NumMarkers");
  if (!ParseUnsigned(markers_text, &header.num_markers)) {
    throw Error::BadInputAtLine(file, 3,
                                "NumMarkers " + Quote(markers_text) + " is not a whole number");
  }
  const std::string_view unit_text = value_of("Units");
  if (!ParseLengthUnit(unit_text, &header.unit)) {
    throw Error::BadInputAtLine(
        file, 3, "unknown length unit " + Quote(unit_text) + " (expected mm, cm or m)");
  }

  if (!lines->Next(&line)) {
    throw Error::BadInputAtLine(file, 4,
                                "truncated TRC header: missing the 'Frame#  Time  <markers>' line");
  }
  io_detail::SplitOn(line, '\t', &cells);
  std::vector<std::string_view> labels;
  for (std::string_view cell : cells) {
    cell = Trim(cell);
    if (!cell.empty()) labels.push_back(cell);
  }
  if (labels.size() < 2 || !EqualsIgnoreCase(labels[0], "Frame#") ||
      !EqualsIgnoreCase(labels[1], "Time")) {
    throw Error::BadInputAtLine(file, 4, "the label line must start with 'Frame#' and 'Time'");
  }
  if (labels.size() - 2 != header.num_markers) {
    throw Error::BadInputAtLine(file, 4,
                                "the label line names " + std::to_string(labels.size() - 2) +
                                    " markers but NumMarkers (line 3) is " +
                                    std::to_string(header.num_markers));
  }
  header.names.reserve(labels.size() - 2);
  for (std::size_t i = 2; i < labels.size(); ++i) header.names.emplace_back(labels[i]);
  return header;
}

// Consumes the optional X1 Y1 Z1 … line after the labels (checking its count) from *lines_io.
void SkipComponentLine(LineReader* lines_io, std::size_t num_markers, const std::string& file) {
  // Line 5 is normally the X1 Y1 Z1 ... line; some writers leave it out. Recognise it by its
  // first cell, which is a component label, not a frame number.
  LineReader& lines = *lines_io;
  LineReader after_labels = lines;
  std::string_view line;
  if (lines.Next(&line) && !IsBlank(line)) {
    std::vector<std::string_view> components;
    io_detail::SplitBlanks(line, &components);
    const char first = components.front()[0];
    if (first == 'X' || first == 'x') {
      if (components.size() != 3 * num_markers) {
        throw Error::BadInputAtLine(file, lines.line_number(),
                                    "the X/Y/Z line has " + std::to_string(components.size()) +
                                        " labels; expected " + std::to_string(3 * num_markers) +
                                        " for " + std::to_string(num_markers) + " markers");
      }
    } else {
      lines = after_labels;  // no component line: this is already data
    }
  }
}

// The number of data rows left in `lines`, checked against the header and the text size.
std::size_t CountDataRows(const LineReader& lines, const TrcHeader& header, std::size_t num_markers,
                          std::string_view text, const std::string& file) {
  // Size the result by what the text holds, never by the header alone.
  const std::size_t num_rows = io_detail::CountNonBlankLines(lines.rest());
  if (header.num_frames != num_rows) {
    throw Error::BadInputAtLine(file, 3,
                                "NumFrames is " + std::to_string(header.num_frames) +
                                    " but the file has " + std::to_string(num_rows) + " data rows");
  }
  // Rows may end early (trailing markers missing), so rows × markers is not bounded by the text
  // size alone; refuse sample counts no plausible file of this size could mean.
  const double max_samples = 16.0 * static_cast<double>(text.size()) + 4096.0;
  if (static_cast<double>(num_rows) * static_cast<double>(num_markers) > max_samples) {
    throw Error::BadInputAtLine(file, 3,
                                std::to_string(num_rows) + " frames × " +
                                    std::to_string(num_markers) +
                                    " markers is far more than the rows of this file hold");
  }
  return num_rows;
}

// True when the text's last line ends with a line break (trailing spaces and tabs aside).
bool EndsWithLineBreak(std::string_view text) {
  std::size_t end = text.size();
  while (end > 0 && (text[end - 1] == ' ' || text[end - 1] == '\t')) --end;
  return end > 0 && (text[end - 1] == '\n' || text[end - 1] == '\r');
}

// The decimal digits of a number cell ("-0.0412" and "4.12e-2": 5).
std::size_t CountDigits(std::string_view cell) {
  return static_cast<std::size_t>(
      std::count_if(cell.begin(), cell.end(), [](char c) { return c >= '0' && c <= '9'; }));
}

// Per coordinate column, over the data rows read so far: the fewest digits of its numbers and
// how many rows had a number there.
struct ColumnDigits {
  std::size_t fewest = std::numeric_limits<std::size_t>::max();
  std::size_t rows = 0;
};

// The last data row of a file that ends without a line break may be cut short (a copy or
// write that stopped): it must hold every cell (2 + 3 · markers; rows elsewhere may end early at
// a marker boundary), and its final number must not have fewer digits than every number of its
// column in the rows before (when at least two rows before have one: a column written with a
// fixed number of digits loses some when cut).
void CheckUnterminatedLastRow(std::string_view line, std::size_t num_markers,
                              const std::vector<ColumnDigits>& columns, const std::string& file,
                              std::int64_t line_number) {
  const std::size_t expected = 2 + 3 * num_markers;
  std::string_view body = line;
  while (!body.empty() && (body.back() == ' ' || body.back() == '\r')) body.remove_suffix(1);
  const std::size_t cells =
      static_cast<std::size_t>(std::count(body.begin(), body.end(), '\t')) + 1;
  if (cells < expected) {
    throw Error::BadInputAtLine(file, line_number,
                                "the last row has " + std::to_string(cells) + " of the " +
                                    std::to_string(expected) +
                                    " cells and the file ends without a line break: it is cut "
                                    "short");
  }
  std::string_view content = body;
  while (!content.empty() && IsSpace(content.back())) content.remove_suffix(1);
  const std::size_t column =
      static_cast<std::size_t>(std::count(content.begin(), content.end(), '\t'));  // 0-based
  const std::size_t tab = content.rfind('\t');
  const std::string_view last =
      Trim(tab == std::string_view::npos ? content : content.substr(tab + 1));
  if (column >= 2 && column - 2 < columns.size() && columns[column - 2].rows >= 2 &&
      CountDigits(last) < columns[column - 2].fewest) {
    throw Error::BadInputAtLine(
        file, line_number,
        "the last row's final number " + Quote(last) + " (column " + std::to_string(column + 1) +
            ") has fewer digits than that column's numbers in every other row and the file ends "
            "without a line break: it is cut short");
  }
}

// Parses the data rows of *lines_io into *out (positions in metres) and times[frame]; the last
// of the num_rows rows is checked as cut short when `unterminated` (CheckUnterminatedLastRow).
void ParseDataRows(LineReader* lines_io, std::size_t num_markers, double units_per_metre,
                   const std::string& file, std::size_t num_rows, bool unterminated,
                   std::vector<double>* times_out, MarkerTrajectories* out) {
  LineReader& lines = *lines_io;
  std::vector<double>& times = *times_out;
  MarkerTrajectories& data = *out;
  std::string_view line;
  std::size_t frame = 0;
  std::string_view cell;
  std::vector<ColumnDigits> columns;
  if (unterminated) columns.resize(3 * num_markers);
  while (lines.Next(&line)) {
    if (IsBlank(line)) continue;
    const std::int64_t line_number = lines.line_number();
    if (unterminated && frame + 1 == num_rows) {
      CheckUnterminatedLastRow(line, num_markers, columns, file, line_number);
    }
    CellCursor cells(line);
    cells.Next(&cell);  // the frame number: informational, but must be a number when present
    double ignored;
    if (!Trim(cell).empty() && !ParseDouble(cell, &ignored)) {
      throw Error::BadInputAtLine(file, line_number,
                                  "frame number " + Quote(Trim(cell)) + " is not a number");
    }
    double time = 0.0;
    cell = {};
    if (!cells.Next(&cell) || !ParseDouble(cell, &time) || !std::isfinite(time)) {
      throw Error::BadInputAtLine(
          file, line_number,
          "column 2: the time " + Quote(Trim(cell)) + " is missing or not a finite number");
    }
    if (frame > 0 && !(time > times[frame - 1])) {
      throw Error::BadInputAtLine(
          file, line_number,
          "time " + FormatNumber(time) + " s is not after the previous row's time");
    }
    times[frame] = time;

    for (std::size_t m = 0; m < num_markers; ++m) {
      std::string_view xyz[3];
      int present = 0;
      while (present < 3 && cells.Next(&xyz[present])) ++present;
      if (present == 0) break;  // the row ends at a marker boundary: the rest is missing
      if (present < 3) {
        bool all_empty = true;
        for (int k = 0; k < present; ++k) all_empty = all_empty && Trim(xyz[k]).empty();
        if (all_empty) break;  // trailing tabs only
        throw Error::BadInputAtLine(file, line_number,
                                    "the row ends inside marker " + std::to_string(m + 1) + " (" +
                                        data.marker_names()[m] +
                                        "): " + std::to_string(cells.index()) +
                                        " cells, expected " + std::to_string(2 + 3 * num_markers));
      }
      const std::size_t first_column = cells.index() - 2;
      Eigen::Vector3d p;
      bool valid = true;
      for (int k = 0; k < 3; ++k) {
        const bool number = ParseCoordinate(xyz[k], file, line_number, first_column + k,
                                            data.marker_names()[m], k, &p[k]);
        if (number && unterminated) {
          ColumnDigits& d = columns[3 * m + k];
          d.fewest = std::min(d.fewest, CountDigits(xyz[k]));
          ++d.rows;
        }
        valid = number && valid;
      }
      if (valid) data.SetSample(frame, m, p / units_per_metre);
    }
    while (cells.Next(&cell)) {
      if (!Trim(cell).empty()) {
        throw Error::BadInputAtLine(
            file, line_number,
            "the row has more than the " + std::to_string(2 + 3 * num_markers) +
                " cells of Frame#, Time and " + std::to_string(num_markers) + " markers");
      }
    }
    ++frame;
  }
}

// Sets out's time base: constant at header.data_rate when every time fits it, else `times`.
void SetTimeBase(const TrcHeader& header, std::size_t num_rows, std::vector<double> times,
                 MarkerTrajectories* out) {
  MarkerTrajectories& data = *out;
  // Constant rate when every time matches it within rounding (files often print 3 decimals).
  bool constant = header.data_rate > 0.0;
  if (constant && num_rows > 0) {
    const double tolerance = std::min(1.0e-3 + 1e-9, 0.25 / header.data_rate);
    for (std::size_t i = 0; i < num_rows && constant; ++i) {
      const double expected = times[0] + static_cast<double>(i) / header.data_rate;
      constant = std::abs(times[i] - expected) <= tolerance;
    }
  }
  if (constant) {
    data.set_time_base(TimeBase::Constant(header.data_rate, num_rows > 0 ? times[0] : 0.0));
  } else if (num_rows > 0) {
    data.set_time_base(TimeBase::Explicit(std::move(times)));
  }
}

}  // namespace

MarkerTrajectories ParseTrc(std::string_view text, const std::string& file) {
  LineReader lines(io_detail::StripBom(text));
  TrcHeader header = ParseHeader(&lines, file);
  const std::size_t num_markers = header.names.size();
  SkipComponentLine(&lines, num_markers, file);
  const std::size_t num_rows = CountDataRows(lines, header, num_markers, text, file);

  MarkerTrajectories data(num_rows, std::move(header.names), TimeBase());
  data.set_source_unit(header.unit);
  const double units_per_metre = UnitsPerMetre(header.unit);
  std::vector<double> times(num_rows);
  ParseDataRows(&lines, num_markers, units_per_metre, file, num_rows, !EndsWithLineBreak(text),
                &times, &data);
  SetTimeBase(header, num_rows, std::move(times), &data);
  return data;
}

MarkerTrajectories ReadTrc(const std::string& path) {
  return ParseTrc(ReadFileToString(path), path);
}

std::string SerializeTrc(const MarkerTrajectories& data, const TrcWriteOptions& options) {
  io_detail::CheckSignificantDigits(options.significant_digits);
  const int digits = options.significant_digits;
  for (const std::string& name : data.marker_names()) {
    if (name.empty() || name.find_first_of("\t\r\n") != std::string::npos ||
        Trim(name).size() != name.size()) {
      throw Error::Usage("cannot write marker name " + Quote(name) +
                         " to a TRC file: it is empty, holds a tab or line break, or has "
                         "leading/trailing blanks");
    }
  }
  if (options.file_name_in_header.find_first_of("\r\n") != std::string::npos) {
    throw Error::Usage("the TRC header file name must not contain a line break");
  }
  const LengthUnit unit = options.unit.value_or(data.source_unit());
  const double units_per_metre = UnitsPerMetre(unit);
  const std::size_t num_frames = data.num_frames();
  const std::size_t num_markers = data.num_markers();
  double rate = data.time_base().rate_hz();
  if (!std::isfinite(rate) || rate < 0.0) rate = 0.0;

  std::string out;
  out.reserve(256 + 16 * num_markers + num_frames * (24 + num_markers * 3 * (digits + 4)));
  out += "PathFileType\t4\t(X/Y/Z)\t";
  out += options.file_name_in_header;
  out +=
      "\nDataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
      "OrigDataStartFrame\tOrigNumFrames\n";
  io_detail::AppendFixed(&out, rate, 6);
  out += '\t';
  io_detail::AppendFixed(&out, rate, 6);
  out += '\t';
  io_detail::AppendUnsigned(&out, num_frames);
  out += '\t';
  io_detail::AppendUnsigned(&out, num_markers);
  out += '\t';
  out += ToString(unit);
  out += '\t';
  io_detail::AppendFixed(&out, rate, 6);
  out += "\t1\t";
  io_detail::AppendUnsigned(&out, num_frames);
  out += "\nFrame#\tTime\t";
  for (const std::string& name : data.marker_names()) {
    out += name;
    out += "\t\t\t";
  }
  out += "\n\t\t";
  for (std::size_t m = 1; m <= num_markers; ++m) {
    for (const char axis : {'X', 'Y', 'Z'}) {
      out += axis;
      io_detail::AppendUnsigned(&out, m);
      out += '\t';
    }
  }
  out += "\n\n";

  for (std::size_t f = 0; f < num_frames; ++f) {
    io_detail::AppendUnsigned(&out, f + 1);
    out += '\t';
    io_detail::AppendGeneral(&out, data.time_base().time_s(f), digits);
    out += '\t';
    for (std::size_t m = 0; m < num_markers; ++m) {
      const Eigen::Vector3d& p = data.position(f, m);
      if (data.valid(f, m) && p.allFinite()) {
        for (int k = 0; k < 3; ++k) {
          const double value = p[k] * units_per_metre;
          if (!std::isfinite(value)) {
            throw Error::Usage("coordinate " + FormatNumber(p[k]) +
                               " m overflows in the TRC unit " + std::string(ToString(unit)));
          }
          io_detail::AppendGeneral(&out, value, digits);
          out += '\t';
        }
      } else {
        out += "\t\t\t";
      }
    }
    out += '\n';
  }
  return out;
}

void WriteTrc(const std::string& path, const MarkerTrajectories& data,
              const TrcWriteOptions& options) {
  TrcWriteOptions resolved = options;
  if (resolved.file_name_in_header.empty()) {
    resolved.file_name_in_header = std::filesystem::path(path).filename().string();
  }
  WriteFileAtomically(path, SerializeTrc(data, resolved));
}

}  // namespace kt
