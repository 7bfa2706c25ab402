// Reading and writing marker trajectories in any supported format, chosen by file extension:
// .c3d (C3D), .trc (OpenSim TRC), .csv (kinetrace trajectory CSV).
#pragma once

#include <optional>
#include <string>

#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/marker_trajectories.h"
#include "kinetrace/core/units.h"

namespace kt {

enum class MarkerFileFormat { kC3d, kTrc, kCsv };

std::string_view ToString(MarkerFileFormat format);  // "c3d", "trc", "csv"

// The format named by the file's extension (case-insensitive). Throws kt::Error (kUsage)
// naming the file when the extension is not one of .c3d, .trc, .csv.
MarkerFileFormat MarkerFileFormatFromPath(const std::string& path);

struct MarkerFile {
  MarkerFileFormat format = MarkerFileFormat::kC3d;
  MarkerTrajectories data;
  // Only for C3D input: processor, storage, every parameter and the rotations of the file.
  std::optional<C3dFile> c3d;
};

// Reads a marker file of any supported format. For C3D, `data` and `c3d->data` are the same
// trajectories (the copy in `c3d` is left empty to avoid holding them twice).
MarkerFile ReadMarkerFile(const std::string& path);

struct MarkerFileWriteOptions {
  // Output length unit; default: the data's source unit.
  std::optional<LengthUnit> unit;
  // C3D only: storage type and parameters to carry over (from a C3D input).
  C3dStorage c3d_storage = C3dStorage::kFloat;
  const C3dParameters* c3d_keep = nullptr;
  // C3D only: rotations to write (typically C3dFile::rotations of a C3D input; see
  // SerializeC3d). TRC and CSV have no place for them: they are not written there.
  const C3dRotations* c3d_rotations = nullptr;
};

// Throws kt::Error (kBadInput) naming `path` when `file` holds no markers (a C3D file with
// only analog channels or rotations), for commands that work on marker trajectories.
void RequireMarkers(const MarkerFile& file, const std::string& path);

// Writes atomically in the format named by the extension of `path`.
void WriteMarkerFile(const std::string& path, const MarkerTrajectories& data,
                     const MarkerFileWriteOptions& options = {});

}  // namespace kt
