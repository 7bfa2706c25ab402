#include "kinetrace/core/io/csv.h"

#include <cmath>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "text_parse.h"

namespace kt {

namespace {

using io_detail::IsBlank;
using io_detail::LineReader;
using io_detail::ParseDouble;
using io_detail::ParseUnsigned;
using io_detail::Quote;
using io_detail::Trim;

bool IsSupportedDelimiter(char c) { return c == ',' || c == ';' || c == '\t'; }

void AppendHeaderCell(std::string* out, const std::string& cell, char delimiter) {
  if (cell.find(delimiter) == std::string::npos && cell.find('"') == std::string::npos) {
    *out += cell;
    return;
  }
  *out += '"';
  for (char c : cell) {
    if (c == '"') *out += '"';
    *out += c;
  }
  *out += '"';
}

// Splits a header line into cells, undoing RFC 4180 quoting.
std::vector<std::string> SplitHeader(std::string_view line, char delimiter,
                                     const std::string& file) {
  std::vector<std::string> cells;
  std::size_t i = 0;
  const std::size_t n = line.size();
  while (true) {
    std::string cell;
    if (i < n && line[i] == '"') {
      ++i;
      bool closed = false;
      while (i < n) {
        if (line[i] == '"') {
          if (i + 1 < n && line[i + 1] == '"') {
            cell += '"';
            i += 2;
            continue;
          }
          ++i;
          closed = true;
          break;
        }
        cell += line[i++];
      }
      if (!closed || (i < n && line[i] != delimiter)) {
        throw Error::BadInputAtLine(file, 1, "malformed quoted header cell " + Quote(cell));
      }
    } else {
      while (i < n && line[i] != delimiter) cell += line[i++];
    }
    cells.push_back(std::move(cell));
    if (i >= n) break;
    ++i;  // the delimiter
  }
  return cells;
}

bool EndsWith(std::string_view s, std::string_view suffix) {
  return s.size() >= suffix.size() && s.substr(s.size() - suffix.size()) == suffix;
}

struct MarkerColumns {
  std::string name;
  std::size_t x = 0;         // the y and z cells follow
  std::size_t residual = 0;  // 0 = absent
  std::size_t cameras = 0;   // 0 = absent
};

// "column 3 (A_x_mm)": the 1-based column and its header cell, for messages.
std::string CellName(const std::vector<std::string>& header, std::size_t column) {
  return "column " + std::to_string(column + 1) + " (" + header[column] + ")";
}

// Parses (or, when `data` is null, only checks) the rows. `header` holds the header cells.
void ParseRows(LineReader lines, char delimiter, const std::vector<std::string>& header,
               std::size_t num_cells, const std::vector<MarkerColumns>& markers,
               double units_per_metre, const std::string& file, MarkerTrajectories* data,
               std::vector<double>* times) {
  std::vector<std::string_view> cells;
  std::string_view line;
  std::size_t frame = 0;
  double previous_time = 0.0;
  while (lines.Next(&line)) {
    if (IsBlank(line)) continue;
    const std::int64_t at = lines.line_number();
    io_detail::SplitOn(line, delimiter, &cells);
    if (cells.size() != num_cells) {
      throw Error::BadInputAtLine(file, at,
                                  "the row has " + std::to_string(cells.size()) +
                                      " cells; the header has " + std::to_string(num_cells));
    }
    double value;
    if (!ParseDouble(cells[0], &value)) {
      throw Error::BadInputAtLine(file, at, "frame " + Quote(Trim(cells[0])) + " is not a number");
    }
    double time;
    if (!ParseDouble(cells[1], &time) || !std::isfinite(time)) {
      throw Error::BadInputAtLine(file, at,
                                  "time_s " + Quote(Trim(cells[1])) + " is not a finite number");
    }
    if (frame > 0 && !(time > previous_time)) {
      throw Error::BadInputAtLine(file, at, "time_s is not after the previous row's time");
    }
    previous_time = time;
    if (times != nullptr) (*times)[frame] = time;
    for (std::size_t m = 0; m < markers.size(); ++m) {
      const MarkerColumns& columns = markers[m];
      int empty = 0;
      int nan = 0;
      Eigen::Vector3d p;
      for (int k = 0; k < 3; ++k) {
        const std::size_t column = columns.x + static_cast<std::size_t>(k);
        const std::string_view cell = Trim(cells[column]);
        const io_detail::SampleCell kind = io_detail::ParseSampleCell(cell, &p[k]);
        if (kind == io_detail::SampleCell::kMissing) {
          ++(cell.empty() ? empty : nan);
        } else if (kind != io_detail::SampleCell::kNumber) {
          throw Error::BadInputAtLine(
              file, at, CellName(header, column) + ": " + io_detail::SampleCellProblem(kind, cell));
        }
      }
      // NaN in any of x, y, z: the sample is missing; empty cells: all three or none.
      if (empty == 3 || nan != 0) continue;
      if (empty != 0) {
        throw Error::BadInputAtLine(file, at,
                                    "marker " + columns.name + " has some but not all of x, y, z");
      }
      double residual = MarkerTrajectories::kUnknownResidual;
      if (columns.residual != 0) {
        const std::string_view cell = Trim(cells[columns.residual]);
        const io_detail::SampleCell kind = io_detail::ParseSampleCell(cell, &residual);
        if (kind != io_detail::SampleCell::kNumber && kind != io_detail::SampleCell::kMissing) {
          throw Error::BadInputAtLine(
              file, at,
              CellName(header, columns.residual) + ": " + io_detail::SampleCellProblem(kind, cell));
        }
        residual /= units_per_metre;
      }
      std::uint64_t mask = 0;
      if (columns.cameras != 0) {
        const std::string_view cell = Trim(cells[columns.cameras]);
        if (!cell.empty() && !ParseUnsigned(cell, &mask)) {
          throw Error::BadInputAtLine(
              file, at,
              CellName(header, columns.cameras) + ": " + Quote(cell) + " is not a camera mask");
        }
      }
      if (data != nullptr) data->SetSample(frame, m, p / units_per_metre, residual, mask);
    }
    ++frame;
  }
}

}  // namespace

std::string SerializeTrajectoriesCsv(const MarkerTrajectories& data,
                                     const CsvWriteOptions& options) {
  const char d = options.delimiter;
  if (!IsSupportedDelimiter(d)) {
    throw Error::Usage("unsupported CSV delimiter " + Quote(std::string(1, d)) +
                       " (use ',', ';' or tab)");
  }
  for (const std::string& name : data.marker_names()) {
    if (name.empty() || name.find_first_of("\r\n") != std::string::npos) {
      throw Error::Usage("cannot write marker name " + Quote(name) +
                         " to CSV: it is empty or holds a line break");
    }
  }
  const std::string unit(ToString(options.unit));
  const double units_per_metre = UnitsPerMetre(options.unit);
  constexpr int kDigits = 15;
  const std::size_t num_frames = data.num_frames();
  const std::size_t num_markers = data.num_markers();

  std::string out;
  out.reserve(64 + 64 * num_markers + num_frames * (24 + num_markers * 5 * (kDigits + 6)));
  out += "frame";
  out += d;
  out += "time_s";
  for (const std::string& name : data.marker_names()) {
    for (const char* axis : {"_x_", "_y_", "_z_"}) {
      out += d;
      AppendHeaderCell(&out, name + axis + unit, d);
    }
    if (options.include_residuals) {
      out += d;
      AppendHeaderCell(&out, name + "_residual_" + unit, d);
    }
    if (options.include_camera_masks) {
      out += d;
      AppendHeaderCell(&out, name + "_cameras", d);
    }
  }
  out += '\n';

  for (std::size_t f = 0; f < num_frames; ++f) {
    io_detail::AppendUnsigned(&out, f + 1);
    out += d;
    io_detail::AppendGeneral(&out, data.time_base().time_s(f), kDigits);
    for (std::size_t m = 0; m < num_markers; ++m) {
      const Eigen::Vector3d& p = data.position(f, m);
      const bool valid = data.valid(f, m) && p.allFinite();
      for (int k = 0; k < 3; ++k) {
        out += d;
        if (!valid) continue;
        const double value = p[k] * units_per_metre;
        if (!std::isfinite(value)) {
          throw Error::Usage("coordinate " + FormatNumber(p[k]) + " m overflows in " + unit);
        }
        io_detail::AppendGeneral(&out, value, kDigits);
      }
      if (options.include_residuals) {
        out += d;
        const double residual = data.residual(f, m);
        if (valid && std::isfinite(residual)) {
          io_detail::AppendGeneral(&out, residual * units_per_metre, kDigits);
        }
      }
      if (options.include_camera_masks) {
        out += d;
        if (valid) io_detail::AppendUnsigned(&out, data.camera_mask(f, m));
      }
    }
    out += '\n';
  }
  return out;
}

void WriteTrajectoriesCsv(const std::string& path, const MarkerTrajectories& data,
                          const CsvWriteOptions& options) {
  WriteFileAtomically(path, SerializeTrajectoriesCsv(data, options));
}

MarkerTrajectories ParseTrajectoriesCsv(std::string_view text, const std::string& file) {
  LineReader lines(io_detail::StripBom(text));
  std::string_view line;
  if (!lines.Next(&line) || IsBlank(line)) {
    throw Error::BadInputAtLine(file, 1, "empty CSV file: expected a 'frame,time_s,...' header");
  }
  if (line.size() < 6 || line.substr(0, 5) != "frame" || !IsSupportedDelimiter(line[5])) {
    throw Error::BadInputAtLine(file, 1,
                                "the header must start with 'frame' and a delimiter (',', ';' or "
                                "tab), got " +
                                    Quote(line));
  }
  const char delimiter = line[5];
  const std::vector<std::string> header = SplitHeader(line, delimiter, file);
  if (header.size() < 2 || header[1] != "time_s") {
    throw Error::BadInputAtLine(file, 1, "the second header cell must be 'time_s'");
  }

  std::vector<MarkerColumns> markers;
  std::string unit_text;
  LengthUnit unit = LengthUnit::kMillimetre;
  for (std::size_t i = 2; i < header.size();) {
    const std::string& cell = header[i];
    std::string name;
    std::string this_unit;
    for (const char* u : {"mm", "cm", "m"}) {
      const std::string suffix = std::string("_x_") + u;
      if (EndsWith(cell, suffix)) {
        name = cell.substr(0, cell.size() - suffix.size());
        this_unit = u;
        break;
      }
    }
    if (this_unit.empty() || name.empty()) {
      throw Error::BadInputAtLine(file, 1,
                                  "header cell " + std::to_string(i + 1) + " " + Quote(cell) +
                                      " is not '<marker>_x_<mm|cm|m>'");
    }
    if (unit_text.empty()) {
      unit_text = this_unit;
      ParseLengthUnit(unit_text, &unit);
    } else if (this_unit != unit_text) {
      throw Error::BadInputAtLine(file, 1,
                                  "header cell " + std::to_string(i + 1) + " uses unit " +
                                      this_unit + " but earlier columns use " + unit_text);
    }
    for (const char* axis : {"_y_", "_z_"}) {
      ++i;
      const std::string expected = name + axis + unit_text;
      if (i >= header.size() || header[i] != expected) {
        throw Error::BadInputAtLine(
            file, 1, "header cell " + std::to_string(i + 1) + " should be " + Quote(expected));
      }
    }
    MarkerColumns columns;
    columns.name = name;
    columns.x = i - 2;
    ++i;
    if (i < header.size() && header[i] == name + "_residual_" + unit_text) columns.residual = i++;
    if (i < header.size() && header[i] == name + "_cameras") columns.cameras = i++;
    markers.push_back(std::move(columns));
  }

  const std::string_view data_text = lines.rest();
  const std::size_t num_rows = io_detail::CountNonBlankLines(data_text);
  const std::size_t num_cells = header.size();
  const double units_per_metre = UnitsPerMetre(unit);
  // Each row holds num_cells − 1 delimiters: more rows × cells than the text can hold means some
  // row is short. Find it without allocating by the count.
  if (static_cast<double>(num_rows) * static_cast<double>(num_cells - 1) >
      static_cast<double>(data_text.size())) {
    ParseRows(lines, delimiter, header, num_cells, markers, units_per_metre, file, nullptr,
              nullptr);
    throw Error::BadInputAtLine(file, 1, "the rows are shorter than the header");
  }

  std::vector<std::string> names;
  names.reserve(markers.size());
  for (const MarkerColumns& columns : markers) names.push_back(columns.name);
  MarkerTrajectories data(num_rows, std::move(names), TimeBase());
  if (!markers.empty()) data.set_source_unit(unit);
  std::vector<double> times(num_rows);
  ParseRows(lines, delimiter, header, num_cells, markers, units_per_metre, file, &data, &times);

  if (num_rows >= 2) {
    const double rate = static_cast<double>(num_rows - 1) / (times.back() - times.front());
    bool constant = std::isfinite(rate) && rate > 0.0;
    for (std::size_t i = 0; i < num_rows && constant; ++i) {
      const double expected = times.front() + static_cast<double>(i) / rate;
      constant = std::abs(times[i] - expected) <= 1e-9 + 1e-12 * std::abs(times[i]);
    }
    data.set_time_base(constant ? TimeBase::Constant(rate, times.front())
                                : TimeBase::Explicit(std::move(times)));
  } else if (num_rows == 1) {
    data.set_time_base(TimeBase::Explicit(std::move(times)));
  }
  return data;
}

MarkerTrajectories ReadTrajectoriesCsv(const std::string& path) {
  return ParseTrajectoriesCsv(ReadFileToString(path), path);
}

}  // namespace kt
