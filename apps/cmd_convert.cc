// kinetrace convert IN OUT [--units mm|m|cm] [--up y|z] [--in-up y|z] [--storage float|int16]
#include <iostream>
#include <map>
#include <string>

#include "commands.h"
#include "kinetrace/core/axes.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/marker_file.h"
#include "options.h"

namespace kt::app {
namespace {

struct ConvertOptions {
  std::string in;
  std::string out;
  std::string units;
  std::string up;
  std::string in_up;
  std::string storage = "float";
  bool quiet = false;
};

UpAxis ParseUp(const std::string& s) { return s == "y" ? UpAxis::kY : UpAxis::kZ; }

// The up axis a file of this format is taken to have when --in-up is not given: TRC files are
// OpenSim's (Y-up), C3D and CSV files are lab data (Z-up).
UpAxis DefaultUp(MarkerFileFormat format) {
  return format == MarkerFileFormat::kTrc ? UpAxis::kY : UpAxis::kZ;
}

int RunConvert(const ConvertOptions& o) {
  // Validate the output type before reading anything.
  MarkerFileFormatFromPath(o.out);
  CheckOutputsDistinct({{"input", o.in}}, {{"output", o.out}});
  MarkerFile f = ReadMarkerFile(o.in);

  if (!o.up.empty()) {
    const UpAxis from = o.in_up.empty() ? DefaultUp(f.format) : ParseUp(o.in_up);
    const UpAxis to = ParseUp(o.up);
    if (from != to) {
      RotatePositions(UpAxisRotation(from, to), &f.data);
      if (f.c3d) RotateRotations(UpAxisRotation(from, to), &f.c3d->rotations);
      if (!o.quiet) {
        std::cerr
            << (from == UpAxis::kZ
                    ? "convert: Z-up -> Y-up, rotated -90 deg about X: (x,y,z) -> (x,z,-y)\n"
                    : "convert: Y-up -> Z-up, rotated +90 deg about X: (x,y,z) -> (x,-z,y)\n");
      }
    } else if (!o.quiet) {
      std::cerr << "convert: input is already " << (to == UpAxis::kY ? "Y" : "Z")
                << "-up, no rotation\n";
    }
  }

  MarkerFileWriteOptions w;
  if (!o.units.empty()) {
    LengthUnit u;
    ParseLengthUnit(o.units, &u);
    w.unit = u;
  }
  w.c3d_storage = o.storage == "int16" ? C3dStorage::kInt16 : C3dStorage::kFloat;
  if (f.c3d) {
    w.c3d_keep = &f.c3d->parameters;
    w.c3d_rotations = &f.c3d->rotations;
    if (!f.c3d->rotations.empty() && MarkerFileFormatFromPath(o.out) != MarkerFileFormat::kC3d &&
        !o.quiet) {
      std::cerr << "convert: warning: the " << f.c3d->rotations.num_rotations()
                << " rotations (C3D ROTATION group) of " << o.in << " are not carried into "
                << ToString(MarkerFileFormatFromPath(o.out)) << " output\n";
    }
  }
  WriteMarkerFile(o.out, f.data, w);
  if (!o.quiet) {
    std::cerr << "convert: wrote " << o.out << " (" << f.data.num_markers() << " markers x "
              << f.data.num_frames() << " frames, ";
    if (f.c3d && !f.c3d->rotations.empty() &&
        MarkerFileFormatFromPath(o.out) == MarkerFileFormat::kC3d) {
      std::cerr << f.c3d->rotations.num_rotations() << " rotations, ";
    }
    std::cerr << ToString(w.unit.value_or(f.data.source_unit())) << ")\n";
  }
  return 0;
}

}  // namespace

void RegisterConvert(CLI::App& app, Runner* runner) {
  auto opts = std::make_shared<ConvertOptions>();
  CLI::App* cmd = app.add_subcommand(
      "convert",
      "Convert marker trajectories between C3D, TRC and CSV (by file extension). Coordinates are "
      "never rotated unless --up is given.");
  cmd->add_option("in", opts->in, "input file (.c3d, .trc, .csv)")->required();
  cmd->add_option("out", opts->out, "output file (.c3d, .trc, .csv); written atomically")
      ->required();
  cmd->add_option("--units", opts->units, "output length unit (default: the input's)")
      ->check(CLI::IsMember({"mm", "cm", "m"}));
  cmd->add_option("--up", opts->up,
                  "rotate so that this axis is up: y (OpenSim) or z (lab); -90/+90 deg about X")
      ->check(CLI::IsMember({"y", "z"}));
  cmd->add_option("--in-up", opts->in_up,
                  "up axis of the input (default: y for TRC, z for C3D and CSV)")
      ->check(CLI::IsMember({"y", "z"}));
  cmd->add_option("--storage", opts->storage, "C3D output: float (default) or int16")
      ->check(CLI::IsMember({"float", "int16"}));
  AddQuietFlag(cmd, &opts->quiet, "print nothing on success");
  cmd->callback([opts, runner] { *runner = [opts] { return RunConvert(*opts); }; });
}

}  // namespace kt::app
