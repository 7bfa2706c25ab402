// TRC (OpenSim / Motion Analysis marker trajectory file): reader and writer.
//
// Layout (tab-delimited text; see formats.md "TRC"):
//
//   PathFileType<TAB>4<TAB>(X/Y/Z)<TAB><file name>
//   DataRate<TAB>CameraRate<TAB>NumFrames<TAB>NumMarkers<TAB>Units<TAB>OrigDataRate<TAB>
//       OrigDataStartFrame<TAB>OrigNumFrames
//   <the values of those keys>
//   Frame#<TAB>Time<TAB><marker 1><TAB><TAB><TAB><marker 2><TAB><TAB><TAB>...
//   <TAB><TAB>X1<TAB>Y1<TAB>Z1<TAB>X2<TAB>Y2<TAB>Z2<TAB>...
//   <blank line>
//   <frame number><TAB><time s><TAB><x1><TAB><y1><TAB><z1><TAB>...
//
// Reading is tolerant where real files vary and strict where the data would be ambiguous:
//  * line endings LF or CRLF; trailing tabs; cells padded with spaces; the blank line after the
//    X/Y/Z line may be absent; blank lines between rows and at the end are skipped;
//  * marker names are the non-empty cells of the label line after "Frame#" and "Time" (so both
//    "name\t\t\t" and the older "\tname\t" spacing work); their count must equal NumMarkers;
//  * the key line may carry extra keys (e.g. StartTime); DataRate, NumFrames, NumMarkers and
//    Units are required; Units is "mm", "cm" or "m" (or a long spelling, see ParseLengthUnit);
//  * a sample is missing (invalid, NaN) when any of its x/y/z cells is empty or NaN ("nan", any
//    case or sign); "inf"/"infinity" and numbers that overflow a double are errors naming the
//    line, column and marker; DataRate and the times must be finite; a row may
//    end early at a marker boundary (the remaining markers are missing); a row that ends inside a
//    marker's x/y/z triple, or has more non-empty cells than 2 + 3·NumMarkers, is an error;
//  * a file that ends without a line break may have been cut in its last row (NumFrames still
//    matches): that row must then hold all 2 + 3·NumMarkers cells (no early end), and its final
//    number must not have fewer digits than every number of its column in the rows before (when
//    two or more rows have one there) — else an error at that line, not a shortened value;
//  * NumFrames must equal the number of data rows (checked before any per-frame allocation);
//  * times must be strictly increasing. When every time t_i matches t_0 + i / DataRate within
//    rounding — 1 ms (files often print 3 decimals, and t_0 itself may be rounded), but at most a
//    quarter of the frame period — the result has a constant TimeBase (DataRate, start t_0);
//    otherwise (or when DataRate is 0) an explicit TimeBase with the times as read;
//  * a UTF-8 byte order mark at the start is skipped.
// Positions are converted to metres; source_unit() records the file's unit. Residuals stay
// unknown (NaN) and camera masks 0: TRC carries neither.
//
// Errors: every malformed input throws kt::Error (kBadInput) naming the file and the 1-based
// line; a file that cannot be read throws kt::Error (kIo).
#pragma once

#include <optional>
#include <string>
#include <string_view>

#include "kinetrace/core/marker_trajectories.h"
#include "kinetrace/core/units.h"

namespace kt {

// Parses TRC text held in memory. `file_name_for_errors` only labels error messages.
MarkerTrajectories ParseTrc(std::string_view text, const std::string& file_name_for_errors);

// Reads and parses the TRC file at `path`.
MarkerTrajectories ReadTrc(const std::string& path);

struct TrcWriteOptions {
  // Length unit of the file; default: data.source_unit().
  std::optional<LengthUnit> unit;
  // Significant digits of every coordinate and time (1..17). The default, 15, makes
  // write → read exact to ≤ 5e-15 relative (the digits are those of %.15g, trailing zeros
  // dropped) while values that came from short decimals print short again ("617.24762" stays
  // "617.24762" after a mm → m → mm round trip). 17 gives a bit-exact round trip in the file
  // unit.
  int significant_digits = 15;
  // Fourth cell of the first line (OpenSim puts the file name there). WriteTrc uses the target's
  // file name (without folders) when this is empty.
  std::string file_name_in_header;
};

// The file text, in the layout OpenSim's TRCFileAdapter writes: the rate cells with 6 decimals
// ("60.000000"), OrigDataStartFrame 1, OrigNumFrames = NumFrames, each marker name followed by
// three tabs, "\t\t" then "Xk\tYk\tZk\t" per marker, a blank line, then one row per frame:
// 1-based frame number, time (seconds), coordinates in the file unit, each followed by a tab
// like OpenSim does. Missing samples are written as empty cells (OpenSim writes "nan"; both read
// back as missing). Lines end with "\n".
// The DataRate cell is the time base's rate (for explicit timestamps, the mean rate); the time
// cells always carry the actual time of each frame (0 when DataRate cannot be known: an explicit
// time base with one frame). The header's file name cell is options.file_name_in_header, empty
// when that is empty. Throws kt::Error (kUsage) when significant_digits is out of range, when a
// marker name is empty, contains a tab or a line break or has leading/trailing blanks (the file
// could not be read back), or when a coordinate overflows in the file unit.
std::string SerializeTrc(const MarkerTrajectories& data, const TrcWriteOptions& options = {});

// Writes SerializeTrc(data, options) to `path` atomically (WriteFileAtomically).
void WriteTrc(const std::string& path, const MarkerTrajectories& data,
              const TrcWriteOptions& options = {});

}  // namespace kt
