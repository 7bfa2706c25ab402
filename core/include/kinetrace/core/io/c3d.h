// C3D reader and writer (c3d.org "The C3D File Format User Guide"; ../shared/docs/formats.md).
//
// Reading accepts all three processor types (Intel, DEC, SGI/MIPS) with int16 or float
// storage, keeps every parameter group, and decodes POINT, ANALOG, TRIAL and the header
// events into a MarkerTrajectories (metres, SI), the ROTATION group into C3dRotations, plus
// the file's bookkeeping in C3dFile.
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

#include <Eigen/Core>
#include <cstddef>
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

// Rigid-body poses of the ROTATION group (C-Motion's ROTATION data type, written by Theia,
// Visual3D, KinaTrax and others; read by ezc3d, Vicon): per rotation and sample a 4×4
// homogeneous matrix that maps the body's local coordinates to the lab's,
// [x_lab; 1] = pose · [x_local; 1], and a reliability value.
//
// File layout (docs/decisions.md "C3D rotations"): a data section of its own starting at
// block ROTATION:DATA_START; per point frame ROTATION:RATIO samples, per sample
// ROTATION:USED rotations of 17 32-bit floats in the file's processor format — the matrix
// column by column, then the reliability. Always floats, whatever the sign of POINT:SCALE.
struct C3dRotations {
  // Sample rate: samples_per_frame × the point frame rate (Hz).
  double rate_hz = 0.0;
  // ROTATION:RATIO, rotation samples per point frame (1 to 32767).
  int samples_per_frame = 1;
  // From ROTATION:LABELS, LABELS2, ... (trimmed; missing ones "ROTATION<n>", n 1-based) and
  // DESCRIPTIONS, DESCRIPTIONS2, ... (missing ones empty). One entry per rotation.
  std::vector<std::string> labels;
  std::vector<std::string> descriptions;
  // poses[s · num_rotations() + r]: sample s (s = frame · samples_per_frame + k) of rotation
  // r. The 3×3 rotation part and the bottom row are unitless, as stored; the translation
  // column is in metres (converted with the POINT:UNITS length unit, mm when absent). An
  // invalid sample's pose is all NaN.
  std::vector<Eigen::Matrix4d> poses;
  // The stored reliability of each sample, same index. A sample is valid when its stored
  // reliability is finite and ≥ 0 and all 16 stored values are finite (ezc3d: reliability
  // < 0 = invalid); the reader sets an invalid sample's reliability to −1.
  std::vector<double> reliability;

  std::size_t num_rotations() const { return labels.size(); }
  std::size_t num_samples() const { return labels.empty() ? 0 : poses.size() / labels.size(); }
  bool empty() const { return labels.empty(); }
  // The fraction of valid samples (0 when there are none).
  double valid_fraction() const;
  bool valid(std::size_t sample, std::size_t rotation) const {
    return reliability[sample * labels.size() + rotation] >= 0.0;
  }
};

// Left-multiplies every valid pose by [R 0; 0 1] (R a lab-frame rotation, as RotatePositions
// applies to marker positions), so that poses and markers stay in the same lab frame.
void RotateRotations(const Eigen::Matrix3d& R, C3dRotations* rotations);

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
  // The ROTATION group's poses (empty when the file has no ROTATION group or ROTATION:USED
  // is 0).
  C3dRotations rotations;
};

// Parses a C3D file held in memory. Sources, in order of preference: points POINT:USED
// (header word 2); scale POINT:SCALE (words 7-8); rate POINT:RATE (words 11-12); data start
// header word 9 (POINT:DATA_START when the word is 0); frames POINT:FRAMES, when 65535
// POINT:LONG_FRAMES or TRIAL:ACTUAL_START_FIELD/ACTUAL_END_FIELD, without POINT:FRAMES the
// TRIAL fields or header words 5 − 4 + 1; first frame TRIAL:ACTUAL_START_FIELD (word 4);
// analog channels ANALOG:USED with samples per frame = header word 3 / ANALOG:USED;
// rotations ROTATION:USED (none without it), ROTATION:RATIO (else ROTATION:RATE / frame rate,
// rounded; else 1), ROTATION:DATA_START, for as many point frames as the points (ROTATION:FRAMES is
// not used). A file needs points, analog channels or rotations. Throws kt::Error (kBadInput)
// naming `file_name_for_errors` and the byte offset for every malformed or inconsistent input:
// bad key byte, unknown processor, parameter records outside the file or not moving forward,
// dimensions larger than the file could hold, missing or non-positive counts and rates,
// DATA_START or frames beyond the end of the file, unknown POINT:UNITS; ROTATION:USED negative,
// ROTATION:RATIO (or RATE / frame rate) below 1 or above 32767, ROTATION:DATA_START missing,
// below block 2, inside the point/analog data or beyond the end of the file, rotation samples
// that do not fit between it and the end of the file.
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
// Rotations (`rotations` non-null and not empty) go to a data section of their own after the
// point/analog data, starting at a block boundary, as float32 in the output processor's format
// (for int16 files too); the writer then owns ROTATION:USED, DATA_START, RATIO, RATE, FRAMES
// (the point frame count), LABELS, DESCRIPTIONS and their continuations; other ROTATION
// parameters of `keep` are kept. Translations are written in the output length unit. An
// invalid sample (reliability < 0 or a non-finite value) is written as 16 NaNs (0 in DEC files,
// which have no NaN) and reliability −1. Without rotations the ROTATION group of `keep` is
// dropped (its DATA_START would point at nothing). Rotations need rate_hz = samples_per_frame ×
// frame rate (within 1e-6 relative), 1 ≤ samples_per_frame ≤ 32767, frames × samples_per_frame
// samples, one reliability per pose, at most 32767 rotations; the header's DATA_START and the
// data must stay within the first 65535 blocks.
//
// Throws kt::Error (kUsage) when `data` cannot be represented: no frames, more than 32767
// markers, more than 255 analog channels or events, more than 2^24 frames, labels longer
// than 255 characters, coordinates or analog samples beyond the float range,
// no constant frame rate, analog rate or sample count inconsistent with the frames, non-finite
// analog samples, a value outside the DEC float range, a parameter section over 255 blocks,
// rotations inconsistent with the frames as above or with a pose value beyond the float range.
std::string SerializeC3d(const MarkerTrajectories& data, const C3dWriteOptions& options = {},
                         const C3dParameters* keep = nullptr,
                         const C3dRotations* rotations = nullptr);

// SerializeC3d, written atomically to `path` (WriteFileAtomically). Throws kt::Error as
// SerializeC3d, kIo when the file cannot be written.
void WriteC3d(const std::string& path, const MarkerTrajectories& data,
              const C3dWriteOptions& options = {}, const C3dParameters* keep = nullptr,
              const C3dRotations* rotations = nullptr);

}  // namespace kt
