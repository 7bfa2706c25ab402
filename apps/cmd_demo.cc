// kinetrace demo [--out DIR] [--data DIR]
//
// The embedded demo. The full pipeline demo (synthetic multi-camera footage → calibration →
// reconstruction → diagnosis → smoothing → skeleton fit, scored against ground truth) needs the
// later stages; until they exist, the demo runs the most complete part of the pipeline that
// exists — the foundation and the smoothing stage: it reads the reference C3D trials of every
// processor/storage variant, checks that they agree, converts them through TRC and C3D and back,
// loads a real four-camera rig and reprojects that rig's own triangulated board corners, scores
// smoothing methods against the Pezzack accelerometer, and smooths a whole Vicon trial. It says
// so when it starts.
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
#include "kinetrace/smoothing/trajectory_smoothing.h"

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

// Step 4: smoothing against truth — the Pezzack benchmark (angle filmed + accelerometer).
bool DemoPezzack(const fs::path& data) {
  std::cout << "\n[4] Smoothing against an accelerometer (Pezzack 1977, 142 frames at 49.75 Hz)\n";
  std::istringstream in(ReadFileToString((data / "smoothing" / "pezzack.txt").string()));
  std::string line;
  std::vector<double> noisy, accel;
  while (std::getline(in, line)) {
    double t = 0, r = 0, n = 0, a = 0;
    if (std::sscanf(line.c_str(), "%lf %lf %lf %lf", &t, &r, &n, &a) == 4) {
      noisy.push_back(n);
      accel.push_back(a);
    }
  }
  const auto n = static_cast<Eigen::Index>(noisy.size());
  const Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(n, 0.0, 0.0201 * static_cast<double>(n - 1));
  const Eigen::MatrixXd y = Eigen::Map<const Eigen::VectorXd>(noisy.data(), n);
  const Eigen::VectorXd truth = Eigen::Map<const Eigen::VectorXd>(accel.data(), n);
  std::printf("    %-34s %12s %18s\n", "method (automatic parameter)", "cutoff",
              "accel RMSE rad/s2");
  bool ok = true;
  struct Config {
    const char* name;
    smoothing::Method method;
    smoothing::CutoffSelector selector;
  };
  const Config configs[] = {
      {"quintic GCV spline", smoothing::Method::kSpline, smoothing::CutoffSelector::kGcv},
      {"Butterworth, Challis 1999 cutoff", smoothing::Method::kButterworth,
       smoothing::CutoffSelector::kChallis1999},
      {"Wiener filter", smoothing::Method::kWiener, smoothing::CutoffSelector::kGcv}};
  for (const Config& c : configs) {
    smoothing::SeriesSmoothingOptions so;
    so.method = c.method;
    so.selector = c.selector;
    so.derivatives = 2;
    const smoothing::SeriesSmoothing s = smoothing::SmoothSeries(t, y, Eigen::VectorXd(), so);
    const double rmse =
        std::sqrt((s.derivatives[1].col(0) - truth).squaredNorm() / static_cast<double>(n));
    const smoothing::SeriesReport& r = s.reports[0];
    const double fc = r.segments[static_cast<std::size_t>(r.main_segment)].cutoff_hz;
    if (c.method == smoothing::Method::kWiener) {
      std::printf("    %-34s %12s %18.2f\n", c.name, "(spectra)", rmse);
    } else {
      std::printf("    %-34s %9.2f Hz %18.2f\n", c.name, fc, rmse);
    }
    ok = ok && rmse < 5.0;
  }
  std::cout << "    (published: quintic GCV spline 4.37, Challis 4.83)\n";
  return ok;
}

// Step 5: a whole Vicon trial, every marker smoothed (x/y/z share p), velocities and
// accelerations.
bool DemoSmoothTrial(const fs::path& data, const fs::path& out) {
  std::cout << "\n[5] Smoothing a whole trial (vicon_zerowire.c3d): quintic GCV spline per "
               "marker, x/y/z sharing p\n";
  const C3dFile f = ReadC3d((data / "c3d" / "c3d_org_sample32" / "vicon_zerowire.c3d").string());
  smoothing::SeriesSmoothingOptions so;
  const auto t0 = std::chrono::steady_clock::now();
  const smoothing::TrajectorySmoothingResult r = smoothing::SmoothTrajectories(f.data, so);
  const double seconds = Seconds(t0);
  std::vector<double> cutoffs;
  double sum_sq = 0.0;
  std::size_t samples = 0;
  for (std::size_t m = 0; m < f.data.num_markers(); ++m) {
    for (const smoothing::SeriesReport& rep : r.reports[m]) {
      if (rep.main_segment >= 0) {
        cutoffs.push_back(rep.segments[static_cast<std::size_t>(rep.main_segment)].cutoff_hz);
      }
    }
    for (std::size_t i = 0; i < f.data.num_frames(); ++i) {
      if (f.data.valid(i, m) && r.positions.valid(i, m)) {
        sum_sq += (f.data.position(i, m) - r.positions.position(i, m)).squaredNorm();
        ++samples;
      }
    }
  }
  const double rms_mm = samples ? std::sqrt(sum_sq / static_cast<double>(samples)) * 1e3 : NAN;
  const std::optional<double> median_fc = Quantile(&cutoffs, 0.5);
  WriteTrc((out / "vicon_zerowire.smoothed.trc").string(), r.positions);
  std::printf(
      "    %zu markers smoothed in %.1f ms; equivalent cutoff median %.1f Hz; raw-smoothed "
      "RMS %.2f mm\n      -> vicon_zerowire.smoothed.trc\n",
      cutoffs.size(), seconds * 1e3, median_fc.value_or(NAN), rms_mm);
  return samples > 0 && rms_mm < 5.0;
}

int RunDemo(const DemoOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  std::cout
      << "kinetrace demo — foundation and smoothing stages.\n"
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
  const bool ok4 = DemoPezzack(data);
  const bool ok5 = DemoSmoothTrial(data, out);
  const bool ok = ok1 && ok2 && ok3 && ok4 && ok5;
  std::printf("\n%s in %.2f s\n", ok ? "demo: all checks passed" : "demo: FAILED", Seconds(start));
  return ok ? 0 : 1;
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
