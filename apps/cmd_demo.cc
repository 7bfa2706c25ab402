// kinetrace demo [--out DIR] [--data DIR]
//
// The embedded demo. The full pipeline demo (synthetic multi-camera footage → calibration →
// reconstruction → diagnosis → smoothing → skeleton fit, scored against ground truth) needs the
// later stages; until they exist, the demo runs the most complete part of the pipeline that
// exists — the foundation: it reads the reference C3D trials of every processor/storage
// variant, checks that they agree, converts them through TRC and C3D and back, and loads a real
// four-camera rig and reprojects that rig's own triangulated board corners into every camera.
// It says so when it starts.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include "commands.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/caliscope.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/core/io/trc.h"
#include "kinetrace/core/rig.h"
#include "kinetrace/core/trajectory_stats.h"

namespace kt::app {
namespace {

namespace fs = std::filesystem;

struct DemoOptions {
  std::string out = "kinetrace-demo";
  std::string data;
};

std::string FindSharedData(const std::string& given) {
  std::vector<std::string> candidates;
  if (!given.empty()) candidates.push_back(given);
  if (const char* env = std::getenv("KT_SHARED_DATA_DIR"); env && *env) candidates.push_back(env);
  candidates.push_back(KT_DEFAULT_SHARED_DATA_DIR);
  candidates.push_back("../shared/data");
  for (const std::string& c : candidates) {
    if (fs::is_directory(fs::path(c) / "c3d")) return c;
  }
  throw Error(Error::Kind::kUsage,
              "the reference data folder (../shared/data) was not found; pass --data DIR or set "
              "KT_SHARED_DATA_DIR");
}

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// Largest distance (metres) between the valid samples of two trajectory sets of equal shape;
// +inf when shape, validity or labels differ.
double MaxDifference(const MarkerTrajectories& a, const MarkerTrajectories& b) {
  if (a.num_frames() != b.num_frames() || a.marker_names() != b.marker_names()) {
    return INFINITY;
  }
  double worst = 0.0;
  for (std::size_t t = 0; t < a.num_frames(); ++t) {
    for (std::size_t m = 0; m < a.num_markers(); ++m) {
      if (a.valid(t, m) != b.valid(t, m)) return INFINITY;
      if (a.valid(t, m)) worst = std::max(worst, (a.position(t, m) - b.position(t, m)).norm());
    }
  }
  return worst;
}

// Step 1: the same trial stored six ways must decode to the same points.
bool DemoProcessorVariants(const fs::path& data) {
  std::cout << "\n[1] One trial, six encodings (c3d.org sample01: Intel/DEC/SGI x int16/float)\n";
  std::printf("    %-12s %-6s %-6s %7s %7s %9s %12s %14s\n", "file", "cpu", "store", "points",
              "frames", "valid %", "resid med", "max |d| vs pi");
  const char* names[] = {"Eb015pi.c3d", "Eb015pr.c3d", "Eb015vi.c3d",
                         "Eb015vr.c3d", "Eb015si.c3d", "Eb015sr.c3d"};
  MarkerTrajectories reference;
  bool all_ok = true;
  for (const char* name : names) {
    const C3dFile f = ReadC3d((data / "c3d" / "c3d_org_sample01" / name).string());
    const TrajectoryStats s = ComputeTrajectoryStats(f.data);
    if (reference.num_frames() == 0) reference = f.data;
    const double d = MaxDifference(reference, f.data) * 1e3;
    // int16 storage quantises to POINT:SCALE; the variants agree to well under a micrometre
    // between equal storage types and to the quantisation step between int16 and float.
    const bool ok = d < 1.0;
    all_ok = all_ok && ok;
    std::printf("    %-12s %-6s %-6s %7zu %7zu %9.1f %9.3f mm %11.5f mm%s\n", name,
                std::string(ToString(f.processor)).c_str(),
                std::string(ToString(f.storage)).c_str(), s.markers, s.frames,
                100.0 * s.valid_fraction, s.residual_median_m ? *s.residual_median_m * 1e3 : NAN, d,
                ok ? "" : "  MISMATCH");
  }
  return all_ok;
}

// Step 2: real gait trials → statistics, and conversion C3D → TRC (OpenSim, Y-up) → C3D.
bool DemoConversions(const fs::path& data, const fs::path& out) {
  std::cout << "\n[2] Real gait trials: residuals, gaps, conversions through TRC and C3D\n";
  bool all_ok = true;
  const std::vector<fs::path> trials = {data / "c3d" / "c3d_org_sample03" / "gait-raw.c3d",
                                        data / "c3d" / "c3d_org_sample32" / "vicon_zerowire.c3d"};
  for (const fs::path& trial : trials) {
    const auto t0 = std::chrono::steady_clock::now();
    const C3dFile f = ReadC3d(trial.string());
    const double read_s = Seconds(t0);
    const TrajectoryStats s = ComputeTrajectoryStats(f.data);
    std::printf(
        "    %s: %zu markers x %zu frames at %.0f Hz, %.1f %% valid, residual median %.3f mm, "
        "%zu gaps (longest %zu frames), read in %.1f ms\n",
        trial.filename().string().c_str(), s.markers, s.frames, f.data.time_base().rate_hz(),
        100.0 * s.valid_fraction, s.residual_median_m ? *s.residual_median_m * 1e3 : NAN, s.gaps,
        s.longest_gap_frames, read_s * 1e3);

    const std::string stem = trial.stem().string();
    const fs::path trc = out / (stem + ".trc");
    const fs::path c3d = out / (stem + ".roundtrip.c3d");
    WriteTrc(trc.string(), f.data);
    const MarkerTrajectories from_trc = ReadTrc(trc.string());
    WriteC3d(c3d.string(), f.data, {}, &f.parameters);
    const C3dFile from_c3d = ReadC3d(c3d.string());
    const double d_trc = MaxDifference(f.data, from_trc) * 1e3;
    const double d_c3d = MaxDifference(f.data, from_c3d.data) * 1e3;
    // TRC keeps 15 significant digits; float C3D keeps float32 (≈ 2.4e-4 mm at 4 m).
    const bool ok = d_trc < 1e-6 && d_c3d < 1e-3;
    all_ok = all_ok && ok;
    std::printf("      -> %s: max |d| %.2e mm;  -> %s: max |d| %.2e mm%s\n",
                trc.filename().string().c_str(), d_trc, c3d.filename().string().c_str(), d_c3d,
                ok ? "" : "  MISMATCH");
  }
  return all_ok;
}

// Step 3: a real calibrated rig; reproject the rig's own triangulated board corners.
bool DemoRig(const fs::path& data) {
  std::cout << "\n[3] A real 4-camera rig (caliscope, 1280x720, ChArUco): reprojection of its "
               "triangulated corners\n";
  const fs::path dir = data / "camera" / "caliscope_4cam_charuco";
  const Rig rig = ReadCaliscopeCameras((dir / "camera_array.toml").string());

  // 3-D corners per (sync_index, keypoint_id).
  std::map<std::pair<long, long>, Eigen::Vector3d> points;
  {
    std::istringstream in(ReadFileToString((dir / "xyz_CHARUCO.csv").string()));
    std::string line;
    std::getline(in, line);  // header: sync_index,object_id,keypoint_id,x,y,z,frame_time
    while (std::getline(in, line)) {
      long sync = 0, object = 0, key = 0;
      double x = 0, y = 0, z = 0;
      if (std::sscanf(line.c_str(), "%ld,%ld,%ld,%lf,%lf,%lf", &sync, &object, &key, &x, &y, &z) ==
          6) {
        points[{sync, key}] = Eigen::Vector3d(x, y, z);
      }
    }
  }
  std::vector<double> sum_sq(rig.size(), 0.0);
  std::vector<std::size_t> count(rig.size(), 0);
  {
    std::istringstream in(ReadFileToString((dir / "xy_CHARUCO.csv").string()));
    std::string line;
    std::getline(in, line);  // sync_index,cam_id,object_id,keypoint_id,img_loc_x,img_loc_y,...
    while (std::getline(in, line)) {
      long sync = 0, cam = 0, object = 0, key = 0;
      double u = 0, v = 0;
      if (std::sscanf(line.c_str(), "%ld,%ld,%ld,%ld,%lf,%lf", &sync, &cam, &object, &key, &u,
                      &v) != 6) {
        continue;
      }
      const auto it = points.find({sync, key});
      if (it == points.end() || cam < 0 || static_cast<std::size_t>(cam) >= rig.size()) continue;
      const auto px = rig.camera(static_cast<std::size_t>(cam)).Project(it->second);
      if (!px) continue;
      sum_sq[cam] += (*px - Eigen::Vector2d(u, v)).squaredNorm();
      ++count[cam];
    }
  }
  bool ok = true;
  std::printf("    %-8s %10s %10s %12s %14s\n", "camera", "fx px", "corners", "RMS px",
              "centre (m)");
  for (std::size_t i = 0; i < rig.size(); ++i) {
    const Camera& c = rig.camera(i);
    const double rms = count[i] ? std::sqrt(sum_sq[i] / static_cast<double>(count[i])) : NAN;
    const Eigen::Vector3d C = c.Centre();
    std::printf("    %-8s %10.1f %10zu %12.3f   (%5.2f %5.2f %5.2f)\n", c.name().c_str(),
                c.K()(0, 0), count[i], rms, C.x(), C.y(), C.z());
    // caliscope's own triangulated points reproject at 1.2–2.1 px per camera (its board
    // poses and points were optimised jointly, not refit here).
    ok = ok && count[i] > 100 && rms < 2.5;
  }
  return ok;
}

int RunDemo(const DemoOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  std::cout
      << "kinetrace demo — foundation stage.\n"
         "The full demo (synthetic 4-camera footage -> calibration -> reconstruction -> diagnosis\n"
         "-> smoothing -> skeleton fit, scored against ground truth) needs stages that do not "
         "exist\n"
         "yet. This run exercises what does: the file formats and the camera model, on the real\n"
         "reference data in ../shared/data.\n";
  const fs::path data = FindSharedData(o.data);
  const fs::path out = o.out;
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) throw Error::Io(o.out, "cannot create the output folder: " + ec.message());
  std::cout << "data: " << data.string() << "\noutput: " << out.string() << "\n";

  const bool ok1 = DemoProcessorVariants(data);
  const bool ok2 = DemoConversions(data, out);
  const bool ok3 = DemoRig(data);
  std::printf("\n%s in %.2f s\n", ok1 && ok2 && ok3 ? "demo: all checks passed" : "demo: FAILED",
              Seconds(start));
  return ok1 && ok2 && ok3 ? 0 : 1;
}

}  // namespace

void RegisterDemo(CLI::App& app, Runner* runner) {
  auto opts = std::make_shared<DemoOptions>();
  CLI::App* cmd = app.add_subcommand("demo", "Run the embedded demo on the reference data.");
  cmd->add_option("--out", opts->out, "folder for the demo's output files")->capture_default_str();
  cmd->add_option("--data", opts->data,
                  "reference data folder (default: $KT_SHARED_DATA_DIR or ../shared/data)");
  cmd->callback([opts, runner] { *runner = [opts] { return RunDemo(*opts); }; });
}

}  // namespace kt::app
