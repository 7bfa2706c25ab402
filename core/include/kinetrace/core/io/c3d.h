// C3D reader and writer (c3d.org "The C3D File Format User Guide"; ../shared/docs/formats.md).
//
// Reading accepts all three processor types (Intel, DEC, SGI/MIPS) with int16 or float
// storage, keeps every parameter group, and decodes POINT, ANALOG, TRIAL and the header
// events into a MarkerTrajectories (metres, SI) plus the file's bookkeeping in C3dFile.
//
// Residual word W4 of each point (formats.md, NOT ezc3d's byte order): in float files W4 is
// first converted to an integer. The point is invalid when W4 is not finite, negative or has
// bit 15 set (65535.0 occurs). Otherwise (W4 >> 8) & 0x7F is the camera mask (C3D bit k =
// camera k+1, stored as kinetrace bit k) and (W4 & 0xFF) × |POINT:SCALE| is the residual in
// point units. A residual byte of 0 marks a point that is valid but was not measured
// (interpolated, modelled) or whose residual was not written: kinetrace keeps the point valid
// and stores its residual as NaN ("unknown"), keeping the camera mask. "Measured" points are
// therefore exactly the valid points with a finite residual. Invalid points get
// SetMissing (position NaN).
//
// Writing (Intel float by default): a valid sample with a non-finite coordinate is written
// as invalid. W4 = (mask & 0x7F) << 8 | r, where r = round(residual / |scale|) clamped to
// 1..255 for a finite residual (never 0, so a measured point stays measured) and r = 0 for an
// unknown (NaN) residual; invalid points get W4 = −1 and coordinates 0. Float files store
// (float)W4 and a negative POINT:SCALE chosen for residual resolution: |scale| = the smallest
// 1·10^k, 2·10^k or 5·10^k (in output units) that is ≥ max residual / 255, but at least
// 0.001 mm (expressed in the output unit); 0.01 mm when no residual is known. Residuals read
// from a file with |scale| = 0.01 mm and at most 2.55 mm are thus rewritten bit-exactly.
// Int16 files use POINT:SCALE = max(max |coordinate| / 32000, 1 nm); the residual resolution
// is then that scale, and residuals above 255 × scale are clamped.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/c3d_parameters.h"
#include "kinetrace/core/marker_trajectories.h"
#include "kinetrace/core/units.h"

namespace kt {

// Byte order and float format of the file (parameter section byte 4 − 83).
enum class C3dProcessor {
  kIntel,  // 1: little-endian, IEEE floats
  kDec,    // 2: little-endian integers, DEC F-floats
  kMips,   // 3: big-endian, IEEE floats (SGI/MIPS)
};

// How point and analog samples are stored: int16 × POINT:SCALE, or float32.
enum class C3dStorage { kInt16, kFloat };

// "Intel", "DEC", "MIPS"; "int16", "float".
std::string_view ToString(C3dProcessor processor);
std::string_view ToString(C3dStorage storage);

// One event of the header's event table (up to 18 events with 4-character labels).
struct C3dHeaderEvent {
  std::string label;    // trimmed
  double time_s = 0.0;  // as stored (seconds from the start of the capture)
  // Display status byte (header bytes 376..393). The current c3d.org guide: 0x01 = ON
  // (displayed), 0x00 = OFF; older editions said the reverse. The writer stores 0x01.
  bool displayed = true;
};

// Everything read from one C3D file.
struct C3dFile {
  // Marker positions (m), residuals (m, NaN = unknown), camera masks, validity; analog
  // channels (channel units, offset and scales applied); events; time base (constant rate
  // POINT:RATE, start time (first_frame − 1) / rate); source_unit from POINT:UNITS (mm when
  // absent). Marker names from POINT:LABELS, LABELS2, ... (trimmed, duplicates kept; extra
  // labels beyond POINT:USED ignored; missing ones named "POINT<n>", n 1-based), descriptions
  // likewise from POINT:DESCRIPTIONS... Events come from the EVENT group (USED, LABELS,
  // CONTEXTS, TIMES = minutes × 60 + seconds) when it holds any, otherwise from the header
  // event table; times as stored (Vicon: on the time base's clock, frame 1 at 0 s).
  MarkerTrajectories data;
  // Every group and parameter as read (numbers already in host format).
  C3dParameters parameters;
  C3dProcessor processor = C3dProcessor::kIntel;
  C3dStorage storage = C3dStorage::kFloat;
  double point_scale = 1.0;  // POINT:SCALE as used (signed, point units per int16 step)
  int first_frame = 1;       // 1-based, header word 4 or TRIAL:ACTUAL_START_FIELD
  int last_frame = 0;        // first_frame + frames − 1
  int analog_samples_per_frame = 0;
  int max_interpolation_gap = 0;  // header word 6
  int data_start_block = 0;       // 1-based block of the first frame
  std::vector<C3dHeaderEvent> header_events;
};

// Parses a C3D file held in memory. Sources, in order of preference: points POINT:USED
// (header word 2); scale POINT:SCALE (words 7-8); rate POINT:RATE (words 11-12); data start
// header word 9 (POINT:DATA_START when the word is 0); frames POINT:FRAMES, when 65535
// POINT:LONG_FRAMES or TRIAL:ACTUAL_START_FIELD/ACTUAL_END_FIELD, without POINT:FRAMES the
// TRIAL fields or header words 5 − 4 + 1; first frame TRIAL:ACTUAL_START_FIELD (word 4);
// analog channels ANALOG:USED with samples per frame = header word 3 / ANALOG:USED. Throws
// kt::Error (kBadInput) naming `file_name_for_errors` and the byte offset for every malformed or
// inconsistent input: bad key byte, unknown processor, parameter records outside the file or not
// moving forward, dimensions larger than the file could hold, missing or non-positive counts and
// rates, DATA_START or frames beyond the end of the file, unknown POINT:UNITS.
C3dFile ParseC3d(std::string_view bytes, const std::string& file_name_for_errors);

// Reads and parses `path`. Throws kt::Error (kIo when the file cannot be read, kBadInput as
// ParseC3d).
C3dFile ReadC3d(const std::string& path);

struct C3dWriteOptions {
  C3dStorage storage = C3dStorage::kFloat;
  C3dProcessor processor = C3dProcessor::kIntel;
  // Length unit of the written coordinates; default data.source_unit().
  std::optional<LengthUnit> unit;
};

// Encodes `data` as a complete C3D file (padded to a multiple of 512 bytes).
//
// Parameters in `keep` (typically C3dFile::parameters of the file that was read) are written
// back unchanged, except those the writer owns, which are replaced to match `data`:
// POINT:USED, SCALE, RATE, DATA_START, FRAMES, LONG_FRAMES (only when frames > 65535, removed
// otherwise), LABELS, LABELS2..., DESCRIPTIONS, DESCRIPTIONS2..., UNITS; ANALOG:USED, LABELS,
// DESCRIPTIONS, UNITS, RATE, SCALE, OFFSET, GEN_SCALE, FORMAT (always "SIGNED"), BITS (16)
// and the ANALOG:LABELS2.../DESCRIPTIONS2.../UNITS2... continuations (removed);
// TRIAL:ACTUAL_START_FIELD, ACTUAL_END_FIELD; EVENT:USED, LABELS, CONTEXTS,
// TIMES (written when there are events or `keep` has an EVENT group; other EVENT parameters
// from `keep` whose last dimension no longer matches the event count are dropped). Parameters that
// refer to analog channels by number (FORCE_PLATFORM:CHANNEL, ...) are kept as they are: the caller
// must keep the channels consistent.
//
// Events go to the EVENT group (full labels and contexts) and to the header table (first 18,
// labels cut to 4 characters). Analog channels must have rate_hz = k × frame rate for an
// integer k ≥ 1 and k × frames samples. Float files store analog values directly (SCALE 1,
// OFFSET 0, GEN_SCALE 1); int16 files scale each channel to max |value| / 32000.
//
// The header first frame is round(start_time × rate) + 1 (at least 1); the reader's start time
// (first_frame − 1) / rate then reproduces the time base.
//
// Throws kt::Error (kUsage) when `data` cannot be represented: no frames, more than 32767
// markers, more than 255 analog channels or events, more than 2^24 frames, labels longer
// than 255 characters, coordinates or analog samples beyond the float range,
// no constant frame rate, analog rate or sample count inconsistent with the frames, non-finite
// analog samples, a value outside the DEC float range, a parameter section over 255 blocks.
std::string SerializeC3d(const MarkerTrajectories& data, const C3dWriteOptions& options = {},
                         const C3dParameters* keep = nullptr);

// SerializeC3d, written atomically to `path` (WriteFileAtomically). Throws kt::Error as
// SerializeC3d, kIo when the file cannot be written.
void WriteC3d(const std::string& path, const MarkerTrajectories& data,
              const C3dWriteOptions& options = {}, const C3dParameters* keep = nullptr);

}  // namespace kt
