// CSV export of marker trajectories, and a reader of exactly that layout.
//
// Layout (one header line, then one line per frame; lines end with "\n"):
//
//   frame,time_s,<M>_x_<u>,<M>_y_<u>,<M>_z_<u>[,<M>_residual_<u>][,<M>_cameras],<next marker>...
//   1,0.4,670.76,1396.1,-25.106,1.2,5,...
//
//  * <M> is the marker name; <u> the length unit ("mm", "cm" or "m"), the same for every column;
//  * frame is the 1-based frame number, time_s the frame's time in seconds;
//  * <M>_residual_<u> (optional, all markers or none) is the residual; empty when unknown;
//  * <M>_cameras (optional, all markers or none) is the camera mask as an unsigned decimal
//    integer (bit k = camera k contributed; 0 = unknown);
//  * a missing sample has all its cells empty (as written), or NaN ("nan", any case or sign) in
//    any of x, y, z; empty cells for some but not all of x, y, z are an error; a residual cell
//    that is empty or NaN is an unknown residual;
//  * a header cell that contains the delimiter, a double quote or a line break is quoted
//    ("..." with "" for a quote, RFC 4180); data cells never need quoting;
//  * numbers carry 15 significant digits (%.15g, trailing zeros dropped), so write → read is
//    exact to ≤ 5e-15 relative.
// The delimiter is ',' by default; the reader takes it from the header (the character after
// "frame"). Lines may end with CRLF.
#pragma once

#include <string>
#include <string_view>

#include "kinetrace/core/marker_trajectories.h"
#include "kinetrace/core/units.h"

namespace kt {

struct CsvWriteOptions {
  LengthUnit unit = LengthUnit::kMillimetre;
  bool include_residuals = true;
  bool include_camera_masks = false;
  char delimiter = ',';  // ',', ';' or '\t'
};

// The CSV text. Throws kt::Error (kUsage) for an unsupported delimiter, a marker name that is
// empty or holds a line break, or a coordinate that overflows in the unit.
std::string SerializeTrajectoriesCsv(const MarkerTrajectories& data,
                                     const CsvWriteOptions& options = {});

// Writes SerializeTrajectoriesCsv(data, options) to `path` atomically (WriteFileAtomically).
void WriteTrajectoriesCsv(const std::string& path, const MarkerTrajectories& data,
                          const CsvWriteOptions& options = {});

// Parses text in the layout above (as written by SerializeTrajectoriesCsv). Positions and
// residuals are converted to metres and source_unit() is set to the file's unit. Time base:
// constant (rate from the first and last time) when every time matches it within 1e-9 s plus
// 1e-12 relative, else explicit (strictly increasing required); a single frame gives an explicit
// time base with one timestamp. Throws kt::Error (kBadInput, file and line) on anything else:
// unknown header cells, mixed units, a row with the wrong number of cells, non-numeric cells,
// partially empty samples, empty input, and (naming the column and its header cell) a
// coordinate or residual that is infinite ("inf", "infinity") or overflows a double.
MarkerTrajectories ParseTrajectoriesCsv(std::string_view text,
                                        const std::string& file_name_for_errors);

// Reads and parses the CSV file at `path`.
MarkerTrajectories ReadTrajectoriesCsv(const std::string& path);

}  // namespace kt
