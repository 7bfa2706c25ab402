// End-to-end tests of the kinetrace command line: exit codes, messages, outputs.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "cli_support.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/trc.h"
#include "test_support.h"

namespace {

namespace fs = std::filesystem;
using kt::testing::Quote;
using kt::testing::RunKinetrace;
using kt::testing::RunResult;
using kt::testing::SharedData;
using kt::testing::TempDir;

TEST(Cli, VersionAndHelp) {
  RunResult r = RunKinetrace("--version");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("kinetrace 0."), std::string::npos);
  r = RunKinetrace("--help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* sub : {"info", "convert", "demo"}) {
    EXPECT_NE(r.out.find(sub), std::string::npos) << sub;
  }
  r = RunKinetrace("convert --help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("--units"), std::string::npos);
  EXPECT_NE(r.out.find("--up"), std::string::npos);
}

TEST(Cli, UsageErrorsExitTwo) {
  EXPECT_EQ(RunKinetrace("").exit_code, 2);
  EXPECT_EQ(RunKinetrace("frobnicate").exit_code, 2);
  EXPECT_EQ(RunKinetrace("info").exit_code, 2);
  EXPECT_EQ(RunKinetrace("convert a.c3d b.trc --units furlong").exit_code, 2);
  TempDir tmp;
  const RunResult r =
      RunKinetrace("convert " + Quote(SharedData("c3d/c3d_org_sample03/gait-raw.c3d")) + " " +
                   Quote(tmp.file("out.xyz")));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.all.find("out.xyz"), std::string::npos) << r.all;
}

TEST(Cli, UnknownSubcommandIsNamed) {
  const RunResult r = RunKinetrace("frobnicate x");
  EXPECT_EQ(r.exit_code, 2) << r.all;
  EXPECT_NE(r.all.find("unknown subcommand 'frobnicate' (info, convert"), std::string::npos)
      << r.all;
  EXPECT_EQ(RunKinetrace("synth --out /nonexistent/x -q --no-footage --seconds 0.1").all.find("-q"),
            std::string::npos);  // synth takes -q like every other command
}

TEST(Cli, BadInputExitsThreeAndNamesTheFile) {
  TempDir tmp;
  const std::string bad = tmp.file("broken.c3d");
  std::ofstream(bad) << "this is not a c3d file, just text that is long enough to be read";
  const RunResult r = RunKinetrace("info " + Quote(bad));
  EXPECT_EQ(r.exit_code, 3) << r.all;
  EXPECT_NE(r.all.find("broken.c3d"), std::string::npos) << r.all;
}

TEST(Cli, MissingFileExitsOneAndNamesTheFile) {
  const RunResult r = RunKinetrace("info /nonexistent/dir/trial.c3d");
  EXPECT_EQ(r.exit_code, 1) << r.all;
  EXPECT_NE(r.all.find("/nonexistent/dir/trial.c3d"), std::string::npos) << r.all;
}

TEST(Cli, InfoJsonOnGaitRaw) {
  const RunResult r =
      RunKinetrace("info --json " + Quote(SharedData("c3d/c3d_org_sample03/gait-raw.c3d")));
  ASSERT_EQ(r.exit_code, 0) << r.all;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["format"], "c3d");
  EXPECT_EQ(j["points"], 27);
  EXPECT_EQ(j["frames"], 142);
  EXPECT_DOUBLE_EQ(j["rate_hz"].get<double>(), 50.0);
  EXPECT_EQ(j["units"], "mm");
  EXPECT_EQ(j["labels"].size(), 27u);
  EXPECT_EQ(j["processor"], "dec");
  EXPECT_EQ(j["storage"], "int16");
  EXPECT_NEAR(j["residual_median_mm"].get<double>(), 1.17, 0.05);
  // 13 of the 27 labelled markers carry data (the others are never valid): 45.5 % valid.
  EXPECT_NEAR(j["valid_fraction"].get<double>(), 0.455, 0.001);
  EXPECT_EQ(j["markers_never_valid"], 14);
  EXPECT_TRUE(j["analog_channels"].is_number_integer());
}

TEST(Cli, InfoJsonOnTrcHasNullResidualsAndNoProcessor) {
  const RunResult r = RunKinetrace(
      "info --json " +
      Quote(SharedData("opensim/gait2354_synthetic/subject01_synthetic_marker_data.trc")));
  ASSERT_EQ(r.exit_code, 0) << r.all;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["format"], "trc");
  EXPECT_EQ(j["points"], 31);
  EXPECT_EQ(j["frames"], 73);
  EXPECT_DOUBLE_EQ(j["rate_hz"].get<double>(), 60.0);
  EXPECT_EQ(j["units"], "m");
  EXPECT_TRUE(j["residual_median_mm"].is_null());
  EXPECT_TRUE(j["processor"].is_null());
  EXPECT_TRUE(j["storage"].is_null());
  EXPECT_EQ(j["labels"][0], "Sternum");
}

TEST(Cli, InfoTextNamesTheEssentials) {
  const RunResult r =
      RunKinetrace("info " + Quote(SharedData("c3d/c3d_org_sample32/vicon_zerowire.c3d")));
  ASSERT_EQ(r.exit_code, 0) << r.all;
  EXPECT_NE(r.out.find("306 frames"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("100.000 Hz"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("LASI"), std::string::npos) << r.out;
}

TEST(Cli, ConvertC3dToTrcWithUnitsAndUpAxis) {
  TempDir tmp;
  const std::string in = SharedData("c3d/c3d_org_sample03/gait-raw.c3d");
  const std::string out = tmp.file("gait.trc");
  const RunResult r = RunKinetrace("convert " + Quote(in) + " " + Quote(out) + " --units m --up y");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  EXPECT_NE(r.all.find("(x,y,z) -> (x,z,-y)"), std::string::npos) << r.all;
  const kt::C3dFile c3d = kt::ReadC3d(in);
  const kt::MarkerTrajectories trc = kt::ReadTrc(out);
  ASSERT_EQ(trc.num_frames(), c3d.data.num_frames());
  ASSERT_EQ(trc.marker_names(), c3d.data.marker_names());
  EXPECT_EQ(trc.source_unit(), kt::LengthUnit::kMetre);
  std::size_t compared = 0;
  for (std::size_t t = 0; t < trc.num_frames(); ++t) {
    for (std::size_t m = 0; m < trc.num_markers(); ++m) {
      ASSERT_EQ(trc.valid(t, m), c3d.data.valid(t, m));
      if (!trc.valid(t, m)) continue;
      const Eigen::Vector3d& p = c3d.data.position(t, m);
      EXPECT_NEAR((trc.position(t, m) - Eigen::Vector3d(p.x(), p.z(), -p.y())).norm(), 0.0, 1e-9);
      ++compared;
    }
  }
  EXPECT_GT(compared, 1000u);
  // No temporary files left behind.
  std::size_t files = 0;
  for (const auto& e : fs::directory_iterator(tmp.path())) files += e.is_regular_file();
  EXPECT_EQ(files, 1u);
}

TEST(Cli, ConvertRoundTripThroughCsvAndC3dKeepsPoints) {
  TempDir tmp;
  const std::string in = SharedData("c3d/c3d_org_sample32/vicon_zerowire.c3d");
  ASSERT_EQ(RunKinetrace("convert -q " + Quote(in) + " " + Quote(tmp.file("a.csv"))).exit_code, 0);
  ASSERT_EQ(RunKinetrace("convert -q " + Quote(tmp.file("a.csv")) + " " + Quote(tmp.file("b.c3d")))
                .exit_code,
            0);
  const kt::C3dFile a = kt::ReadC3d(in);
  const kt::C3dFile b = kt::ReadC3d(tmp.file("b.c3d"));
  ASSERT_EQ(a.data.num_frames(), b.data.num_frames());
  ASSERT_EQ(a.data.marker_names(), b.data.marker_names());
  double worst = 0;
  for (std::size_t t = 0; t < a.data.num_frames(); ++t) {
    for (std::size_t m = 0; m < a.data.num_markers(); ++m) {
      ASSERT_EQ(a.data.valid(t, m), b.data.valid(t, m));
      if (a.data.valid(t, m)) {
        worst = std::max(worst, (a.data.position(t, m) - b.data.position(t, m)).norm());
      }
    }
  }
  EXPECT_LT(worst, 1e-6);  // 1 µm: CSV keeps enough digits for float C3D data
}

TEST(Cli, FailedConvertLeavesNoOutput) {
  TempDir tmp;
  const std::string bad = tmp.file("bad.trc");
  std::ofstream(bad) << "PathFileType\t4\t(X/Y/Z)\tbad.trc\nnot a header\n";
  const std::string out = tmp.file("out.c3d");
  const RunResult r = RunKinetrace("convert " + Quote(bad) + " " + Quote(out));
  EXPECT_EQ(r.exit_code, 3) << r.all;
  EXPECT_NE(r.all.find("bad.trc"), std::string::npos) << r.all;
  EXPECT_FALSE(fs::exists(out));
  std::size_t files = 0;
  for (const auto& e : fs::directory_iterator(tmp.path())) files += e.is_regular_file();
  EXPECT_EQ(files, 1u);  // only the input
}

}  // namespace

namespace {

TEST(Cli, NoOutputOurReaderWouldReject) {
  // A frame rate a C3D file cannot hold (Δt = 1e-50 s: 1e50 Hz overflows its float) is refused
  // naming the output, not written as rate inf.
  TempDir dir;
  std::ofstream(dir.file("fast.csv"))
      << "frame,time_s,m_x_m,m_y_m,m_z_m\n1,0,1,2,3\n2,1e-50,1,2,3\n3,2e-50,1,2,3\n";
  RunResult r =
      RunKinetrace("convert " + Quote(dir.file("fast.csv")) + " " + Quote(dir.file("fast.c3d")));
  EXPECT_EQ(r.exit_code, 2) << r.all;
  EXPECT_NE(r.all.find(dir.file("fast.c3d")), std::string::npos) << r.all;
  EXPECT_NE(r.all.find("cannot be stored in a C3D file"), std::string::npos) << r.all;
  EXPECT_FALSE(fs::exists(dir.file("fast.c3d")));
  // fit with its report under a path that cannot be a folder: nothing written, not the .mot
  // alone.
  std::ofstream(dir.file("plain")) << "x";
  const std::string g = SharedData("opensim/gait2354_synthetic/");
  r = RunKinetrace("fit --model " + Quote(g + "subject01_simbody.osim") + " --markers " +
                   Quote(g + "subject01_synthetic_marker_data.trc") +
                   " --time-range 0.5 0.6 --out " + Quote(dir.file("ik.mot")) + " --report " +
                   Quote(dir.file("plain/r.json")) + " -q");
  EXPECT_EQ(r.exit_code, 1) << r.all;
  EXPECT_NE(r.all.find("cannot create the folder"), std::string::npos) << r.all;
  EXPECT_FALSE(fs::exists(dir.file("ik.mot")));
}

TEST(Cli, OutputsNeverReplaceInputs) {
  // Each would have replaced a user's file: convert onto its input, smooth's report onto its
  // input, fit's errors onto its coordinates. Exit 2, the input untouched, nothing written.
  kt::testing::TempDir dir;
  const std::string trc = dir.file("m.trc");
  fs::copy_file(SharedData("opensim/gait2354_synthetic/subject01_synthetic_marker_data.trc"), trc);
  const auto size = fs::file_size(trc);
  RunResult r = RunKinetrace("convert " + Quote(trc) + " " + Quote(dir.file("./m.trc")));
  EXPECT_EQ(r.exit_code, 2) << r.all;
  EXPECT_NE(r.all.find("would overwrite input"), std::string::npos) << r.all;
  r = RunKinetrace("smooth " + Quote(trc) + " " + Quote(dir.file("s.trc")) + " --report " +
                   Quote(trc));
  EXPECT_EQ(r.exit_code, 2) << r.all;
  EXPECT_FALSE(fs::exists(dir.file("s.trc")));
  const std::string g = SharedData("opensim/gait2354_synthetic/");
  r = RunKinetrace("fit --model " + Quote(g + "subject01_simbody.osim") + " --markers " +
                   Quote(trc) + " --out " + Quote(dir.file("x.mot")) + " --errors " +
                   Quote(dir.file("x.mot")) + " -q");
  EXPECT_EQ(r.exit_code, 2) << r.all;
  EXPECT_NE(r.all.find("--errors and --out are the same file"), std::string::npos) << r.all;
  EXPECT_FALSE(fs::exists(dir.file("x.mot")));
  EXPECT_EQ(fs::file_size(trc), size);

  // reconstruct's landmarks onto a camera's footage; a run whose artefact is the session's own
  // calibration file.
  const std::string s = dir.file("s");
  ASSERT_EQ(RunKinetrace("synth --out " + Quote(s) +
                         " --cameras 2 --seconds 0.5 --no-footage "
                         "--quiet")
                .exit_code,
            0);
  std::ofstream(dir.file("map.toml")) << "[markers]\ntag_size = 0.08\n"
                                         "tags = [{ id = 0, segment = \"pelvis\" }]\n";
  r = RunKinetrace("reconstruct --calibration " + Quote(s + "/calibration_claimed.toml") +
                   " --footage " + Quote(s + "/trial/cam_0.mkv") + " " +
                   Quote(s + "/trial/cam_1.mkv") + " --markers " + Quote(dir.file("map.toml")) +
                   " --fps 60 --out " + Quote(s + "/trial/cam_1.mkv") + " -q");
  EXPECT_EQ(r.exit_code, 2) << r.all;
  EXPECT_NE(r.all.find("would overwrite cam_1 trial footage"), std::string::npos) << r.all;
  fs::copy_file(s + "/calibration_claimed.toml", s + "/calibration.toml");
  const std::string session = kt::ReadFileToString(s + "/session.toml");
  const std::string claimed = "file = \"calibration_claimed.toml\"";
  ASSERT_NE(session.find(claimed), std::string::npos);
  std::string edited = session;
  edited.replace(session.find(claimed), claimed.size(), "file = \"calibration.toml\"");
  std::ofstream(s + "/session.toml") << edited;
  r = RunKinetrace("run " + Quote(s + "/session.toml") + " --out " + Quote(s) + " -q");
  EXPECT_EQ(r.exit_code, 2) << r.all;
  EXPECT_NE(r.all.find("would overwrite the session's calibration file"), std::string::npos)
      << r.all;
  EXPECT_FALSE(fs::exists(s + "/run.json"));
}

TEST(Cli, DemoRunsThePipelineOnASyntheticSessionAndScoresIt) {
  TempDir tmp;
  const RunResult r =
      RunKinetrace("demo --out " + Quote(tmp.file("demo")) +
                   " --cameras 3 --resolution 640x480 --seconds 0.5 --realism ideal --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  for (const char* text :
       {"calibration (from footage)", "landmarks, raw", "decision stage", "time per stage",
        "real-time factor", "for the trial alone", "report.html"}) {
    EXPECT_NE(r.out.find(text), std::string::npos) << text << "\n" << r.out;
  }
  const fs::path d = tmp.path() / "demo";
  EXPECT_TRUE(fs::exists(d / "session" / "session.toml"));
  EXPECT_TRUE(fs::exists(d / "run" / "calibration.toml"));
  EXPECT_TRUE(fs::exists(d / "run" / "report.html"));
  std::ifstream in(d / "demo.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  // Calibrated from rendered footage: close to the truth.
  EXPECT_LT(j["calibration"]["focal_pct"].get<double>(), 2.0);
  EXPECT_LT(j["calibration"]["rotation_deg"].get<double>(), 2.0);  // 3 small cameras, 0.5 s
  EXPECT_TRUE(j["landmark_rmse_raw_mm"].is_number());
  // 3 cameras of 640×480 in the compact lab calibrate to ≈ 0.8° and 11 mm (measured; the
  // 4 × 720p demo gets 0.017° and 0.7 mm): this checks the pipeline runs and scores, not accuracy.
  EXPECT_LT(j["landmark_rmse_raw_mm"].get<double>(), 15.0);
  EXPECT_TRUE(j["seconds"].contains("reconstruct"));
  // The footage the real-time factor counts: the trial and the calibration footage it rendered.
  EXPECT_DOUBLE_EQ(j["footage_seconds"]["trial"].get<double>(), 0.5);
  EXPECT_GT(j["footage_seconds"]["calibration"].get<double>(), 0.0);
  EXPECT_GT(j["footage_seconds"]["calibration_fps"].get<double>(), 0.0);
}

}  // namespace

namespace {

// A signal table: t, s (a sinusoid with deterministic "noise"), w (weights).
std::string WriteSignalCsv(const TempDir& dir) {
  const std::string path = dir.file("signal.csv");
  std::ofstream out(path);
  out << "t,s,w\n";
  for (int i = 0; i < 200; ++i) {
    const double t = i * 0.01;
    const double noise = 0.002 * std::sin(12345.678 * i * i);
    out << t << "," << std::sin(2.0 * M_PI * t) + noise << ",1\n";
  }
  return path;
}

TEST(CliSmooth, CsvSplineWritesDerivativesAndReportKeys) {
  TempDir tmp;
  const std::string in = WriteSignalCsv(tmp);
  const RunResult r =
      RunKinetrace("smooth " + Quote(in) + " " + Quote(tmp.file("out.csv")) +
                   " --weights-column w --derivatives 2 --report " + Quote(tmp.file("r.json")));
  ASSERT_EQ(r.exit_code, 0) << r.all;
  std::ifstream csv(tmp.file("out.csv"));
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header, "t,s,s_d1,s_d2");
  std::ifstream rep(tmp.file("r.json"));
  const nlohmann::json j = nlohmann::json::parse(rep);
  const nlohmann::json& s = j["signals"]["s"];
  EXPECT_EQ(s["method"], "spline");
  for (const char* key :
       {"p", "gcv", "msr", "dof_residual", "mse_estimate", "variance_gm", "cutoff_hz"}) {
    EXPECT_TRUE(s.contains(key)) << key;
    EXPECT_TRUE(s[key].is_number()) << key;
  }
  EXPECT_FALSE(j["signals"].contains("w"));  // the weights column is not a signal
  // The smoothed velocity at t = 1 s is 2π·cos(2π) = 2π within the noise.
  std::string line;
  for (int i = 0; i <= 100; ++i) std::getline(csv, line);
  double t, v, d1, d2;
  ASSERT_EQ(std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf", &t, &v, &d1, &d2), 4) << line;
  EXPECT_NEAR(t, 1.0, 1e-12);
  EXPECT_NEAR(d1, 2.0 * M_PI, 0.1);
  EXPECT_NEAR(d2, 0.0, 2.0);
}

TEST(CliSmooth, ButterworthWithAutomaticCutoffReportsIt) {
  TempDir tmp;
  const std::string in = WriteSignalCsv(tmp);
  for (const char* sel : {"gcv", "challis", "challis1999", "winter", "snr"}) {
    const RunResult r = RunKinetrace("smooth " + Quote(in) + " " + Quote(tmp.file("b.csv")) +
                                     " --weights-column w --method butterworth --selector " + sel +
                                     " --report " + Quote(tmp.file("b.json")));
    ASSERT_EQ(r.exit_code, 0) << sel << r.all;
    std::ifstream rep(tmp.file("b.json"));
    const nlohmann::json j = nlohmann::json::parse(rep);
    const double fc = j["signals"]["s"]["cutoff_hz"].get<double>();
    EXPECT_GT(fc, 0.5) << sel;
    EXPECT_LT(fc, 25.0) << sel;
    EXPECT_EQ(j["signals"]["s"]["cutoff_source"], sel);
  }
}

TEST(CliSmooth, MarkerFileToTrcAndUsageErrors) {
  TempDir tmp;
  const std::string in = SharedData("c3d/c3d_org_sample32/vicon_zerowire.c3d");
  const RunResult r = RunKinetrace("smooth " + Quote(in) + " " + Quote(tmp.file("s.trc")) +
                                   " --joint --report " + Quote(tmp.file("s.json")));
  ASSERT_EQ(r.exit_code, 0) << r.all;
  const kt::MarkerTrajectories raw = kt::ReadC3d(in).data;
  const kt::MarkerTrajectories s = kt::ReadTrc(tmp.file("s.trc"));
  ASSERT_EQ(s.num_frames(), raw.num_frames());
  const std::size_t m = *raw.FindMarker("LASI");
  double worst = 0.0;
  for (std::size_t t = 0; t < raw.num_frames(); ++t) {
    if (raw.valid(t, m) && s.valid(t, m)) {
      worst = std::max(worst, (raw.position(t, m) - s.position(t, m)).norm());
    }
  }
  EXPECT_GT(worst, 0.0);    // it did smooth
  EXPECT_LT(worst, 0.005);  // but stays within the marker noise (mm-level)
  std::ifstream rep(tmp.file("s.json"));
  EXPECT_TRUE(nlohmann::json::parse(rep)["signals"].contains("LASI"));

  EXPECT_EQ(
      RunKinetrace("smooth " + Quote(in) + " " + Quote(tmp.file("x.trc")) + " --mode p").exit_code,
      2);
  EXPECT_EQ(
      RunKinetrace("smooth " + Quote(in) + " " + Quote(tmp.file("x.trc")) + " --m 9").exit_code, 2);
  EXPECT_FALSE(fs::exists(tmp.file("x.trc")));
}

// Out-of-range, NaN or infinite option values: a short usage error naming the option and the
// bound (%g), not DBL_MAX in 309 digits.
TEST(Cli, OptionRangeErrorsAreShortAndNameTheOption) {
  const struct {
    std::string args, option, bound;
  } cases[] = {
      {"reconstruct --calibration c.toml --footage a.mp4 b.mp4 --markers m.toml --out o.c3d "
       "--max-reprojection-px -1",
       "--max-reprojection-px", "> 0"},
      {"reconstruct --calibration c.toml --footage a.mp4 b.mp4 --markers m.toml --out o.c3d "
       "--fps nan",
       "--fps", "from 0.001 to 100000"},
      {"diagnose l.c3d --residuals r.csv --calibration c.toml --false-alarm-rate 0.9",
       "--false-alarm-rate", "from 1e-12 to 0.5"},
      {"diagnose l.c3d --residuals r.csv --calibration c.toml --noise-px inf", "--noise-px",
       ">= 0"},
      {"smooth a.csv b.csv --max-gap -1e308", "--max-gap", ">= 0"},
      {"fit --model m.osim --markers m.trc --out o.mot --threads -1", "--threads", ">= 0"},
      {"synth --out s --fps 0", "--fps", "> 0"},
      {"synth --out s --height 3", "--height", "from 1 to 2.3"},
  };
  for (const auto& c : cases) {
    const RunResult r = RunKinetrace(c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << r.all;
    EXPECT_LT(r.all.size(), 200u) << r.all;
    EXPECT_NE(r.all.find(c.option + ": must be a finite number " + c.bound), std::string::npos)
        << r.all;
  }
}

}  // namespace
