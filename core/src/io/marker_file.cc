#include "kinetrace/core/io/marker_file.h"

#include <utility>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/csv.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/trc.h"

namespace kt {

std::string_view ToString(MarkerFileFormat format) {
  switch (format) {
    case MarkerFileFormat::kC3d:
      return "c3d";
    case MarkerFileFormat::kTrc:
      return "trc";
    case MarkerFileFormat::kCsv:
      return "csv";
  }
  return "c3d";
}

MarkerFileFormat MarkerFileFormatFromPath(const std::string& path) {
  const std::string ext = FileExtension(path);
  if (ext == "c3d") return MarkerFileFormat::kC3d;
  if (ext == "trc") return MarkerFileFormat::kTrc;
  if (ext == "csv") return MarkerFileFormat::kCsv;
  throw Error(Error::Kind::kUsage,
              "unknown marker file type '." + ext + "' (expected .c3d, .trc or .csv)", path);
}

MarkerFile ReadMarkerFile(const std::string& path) {
  MarkerFile out;
  out.format = MarkerFileFormatFromPath(path);
  switch (out.format) {
    case MarkerFileFormat::kC3d: {
      C3dFile c3d = ReadC3d(path);
      out.data = std::move(c3d.data);
      c3d.data = MarkerTrajectories();
      out.c3d = std::move(c3d);
      break;
    }
    case MarkerFileFormat::kTrc:
      out.data = ReadTrc(path);
      break;
    case MarkerFileFormat::kCsv:
      out.data = ReadTrajectoriesCsv(path);
      break;
  }
  return out;
}

void RequireMarkers(const MarkerFile& file, const std::string& path) {
  if (file.data.num_markers() > 0) return;
  std::string what;
  if (!file.data.analog.empty()) {
    what = std::to_string(file.data.analog.num_channels()) + " analog channels";
  }
  if (file.c3d && !file.c3d->rotations.empty()) {
    what += (what.empty() ? "" : " and ") + std::to_string(file.c3d->rotations.num_rotations()) +
            " rotations";
  }
  throw Error::BadInput(path, "no markers in the file" +
                                  (what.empty() ? std::string() : " (it holds only " + what + ")"));
}

void WriteMarkerFile(const std::string& path, const MarkerTrajectories& data,
                     const MarkerFileWriteOptions& options) {
  switch (MarkerFileFormatFromPath(path)) {
    case MarkerFileFormat::kC3d: {
      C3dWriteOptions o;
      o.storage = options.c3d_storage;
      o.unit = options.unit;
      WriteC3d(path, data, o, options.c3d_keep, options.c3d_rotations);
      break;
    }
    case MarkerFileFormat::kTrc: {
      TrcWriteOptions o;
      o.unit = options.unit;
      WriteTrc(path, data, o);
      break;
    }
    case MarkerFileFormat::kCsv: {
      CsvWriteOptions o;
      o.unit = options.unit.value_or(data.source_unit());
      WriteTrajectoriesCsv(path, data, o);
      break;
    }
  }
}

}  // namespace kt
