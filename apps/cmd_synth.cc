// kinetrace synth --out DIR [--cameras N] [--resolution WxH] [--fps F] [--seconds S]
//   [--motion walk|impact] [--noise DN] [--blur PX] [--format raw|ffv1|mp4|png] [--fault SPEC ...]
//   [--seed K] [--board aprilgrid|charuco] [--inverted-board] [--tag-size M] [--print-scale S]
//   [--tag-bend-radius M]
//   [--soft-tissue S] [--height M]
//   [--no-footage]
//   [--camera-fps F0,F1,...] [--background plain|textured] [--exposure-ms E]
//   [--supersampling N] [--no-bodies] [--volume XxZ] [--walk-speed M/S] [--fov DEG]
//   [--camera-distance M] [--camera-arc DEG] [--camera-arc-centre DEG]
//   [--camera-height M] [--realism ideal|lab|webcam|phone] [--line-delay-us D[,D...]]
//   [--codec h264|h265] [--bitrate-mbps R] [--f-number N] [--focus-m M] [--pixel-pitch-um P]
//   [--vignetting V] [--full-well-e E] [--read-noise-e E] [--gain G] [--adc-bits B]
//   [--flicker F] [--threads N] [--quiet]
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#include "commands.h"
#include "kinetrace/core/error.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/synthetic/faults.h"
#include "kinetrace/synthetic/realism.h"
#include "kinetrace/synthetic/session_writer.h"
#include "options.h"
#include "progress.h"

namespace kt::app {
namespace {

// The options bound straight into SynthOptions, plus those that are parsed or combined.
struct SynthCli {
  synthetic::SynthOptions o;
  std::string out;
  std::string resolution = "1280x720";
  std::string volume = "4x3";
  std::string format = "raw";
  std::vector<std::string> faults;
  std::string board = "aprilgrid";
  bool inverted_board = false;
  double tag_size = 0.08;
  double height = 1.75;
  bool no_footage = false;
  std::string camera_fps;  // "" or one rate per camera, comma-separated
  std::string background = "plain";
  double exposure_ms = 0.0;
  bool no_bodies = false;
  bool quiet = false;
  std::string realism = "ideal";
  std::string line_delay_us;  // "" or one delay for all cameras or one per camera
  std::string codec = "h264";
  double bitrate_mbps = 0.0;
  CLI::App* command = nullptr;  // to tell given options from defaults

  bool Given(const char* option) const { return command->get_option(option)->count() > 0; }
};

// The options a realism preset sets, each taken from the preset unless given on the command line.
struct PresetField {
  const char* option;
  void (*take)(synthetic::SynthOptions& to, const synthetic::SynthOptions& from);
};
constexpr PresetField kPresetFields[] = {
    {"--fps", [](auto& to, const auto& from) { to.scene.fps = from.scene.fps; }},
    {"--blur",
     [](auto& to, const auto& from) { to.render.blur_sigma_px = from.render.blur_sigma_px; }},
    {"--exposure-ms", [](auto& to, const auto& from) { to.exposure_s = from.exposure_s; }},
    {"--format", [](auto& to, const auto& from) { to.format = from.format; }},
    {"--background",
     [](auto& to, const auto& from) { to.textured_background = from.textured_background; }},
    {"--line-delay-us",
     [](auto& to, const auto& from) { to.scene.line_delay_s = from.scene.line_delay_s; }},
    {"--codec", [](auto& to, const auto& from) { to.encoding.codec = from.encoding.codec; }},
    {"--bitrate-mbps",
     [](auto& to, const auto& from) { to.encoding.bitrate_bps = from.encoding.bitrate_bps; }},
    {"--f-number", [](auto& to, const auto& from) { to.lens.f_number = from.lens.f_number; }},
    {"--focus-m",
     [](auto& to, const auto& from) { to.lens.focus_distance_m = from.lens.focus_distance_m; }},
    {"--pixel-pitch-um",
     [](auto& to, const auto& from) { to.lens.pixel_pitch_um = from.lens.pixel_pitch_um; }},
    {"--vignetting",
     [](auto& to, const auto& from) {
       to.lens.corner_illumination = from.lens.corner_illumination;
     }},
    {"--full-well-e",
     [](auto& to, const auto& from) { to.sensor.full_well_e = from.sensor.full_well_e; }},
    {"--read-noise-e",
     [](auto& to, const auto& from) { to.sensor.read_noise_e = from.sensor.read_noise_e; }},
    {"--gain", [](auto& to, const auto& from) { to.sensor.gain = from.sensor.gain; }},
    {"--adc-bits", [](auto& to, const auto& from) { to.sensor.adc_bits = from.sensor.adc_bits; }},
    {"--flicker",
     [](auto& to, const auto& from) { to.sensor.flicker_sigma = from.sensor.flicker_sigma; }},
};
constexpr const char* kSensorOptions[] = {"--full-well-e", "--read-noise-e", "--gain", "--adc-bits",
                                          "--flicker"};

// "60,60,50" → {60, 60, 50}; every entry a finite number, > 0 (or ≥ 0 with `allow_zero`).
std::vector<double> ParseNumbers(const std::string& text, const std::string& option,
                                 const std::string& what, bool allow_zero) {
  std::vector<double> rates;
  std::size_t begin = 0;
  while (true) {
    const std::size_t end = text.find(',', begin);
    const std::string item = text.substr(begin, end == std::string::npos ? end : end - begin);
    char* stop = nullptr;
    const double r = std::strtod(item.c_str(), &stop);
    if (item.empty() || stop != item.c_str() + item.size() || !std::isfinite(r) ||
        !(allow_zero ? r >= 0.0 : r > 0.0)) {
      throw Error::Usage(option + ": '" + item + "' is not " + what);
    }
    rates.push_back(r);
    if (end == std::string::npos) break;
    begin = end + 1;
  }
  return rates;
}

int RunSynth(const SynthCli& c) {
  synthetic::SynthOptions o = c.o;
  int w = 0, h = 0;
  char x = 0;
  if (std::sscanf(c.resolution.c_str(), "%d%c%d", &w, &x, &h) != 3 || (x != 'x' && x != 'X') ||
      w < 64 || h < 48 || w > 8192 || h > 8192) {
    throw Error::Usage("--resolution must be WIDTHxHEIGHT, e.g. 1280x720");
  }
  double vx = 0.0, vz = 0.0;
  if (std::sscanf(c.volume.c_str(), "%lf%c%lf", &vx, &x, &vz) != 3 || (x != 'x' && x != 'X') ||
      !(vx >= 0.5 && vx <= 20.0) || !(vz >= 0.5 && vz <= 20.0)) {
    throw Error::Usage("--volume must be XxZ in metres (each 0.5-20), e.g. 4x3");
  }
  o.scene.rig.volume_x_m = vx;
  o.scene.rig.volume_z_m = vz;
  o.scene.rig.width = w;
  o.scene.rig.height = h;
  // The walk is centred in the volume: from −speed·T/2 to +speed·T/2 (0: on a treadmill).
  o.scene.walk.start_x_m = -0.5 * o.scene.walk.speed_m_s * o.scene.seconds;
  if (!c.camera_fps.empty()) {
    o.scene.camera_fps =
        ParseNumbers(c.camera_fps, "--camera-fps", "a positive frame rate (e.g. 60,60,50)", false);
    if (static_cast<int>(o.scene.camera_fps.size()) != o.scene.rig.cameras) {
      throw Error::Usage("--camera-fps gives " + std::to_string(o.scene.camera_fps.size()) +
                         " rates for " + std::to_string(o.scene.rig.cameras) + " cameras");
    }
  }
  o.scene.render_bodies = !c.no_bodies;
  o.textured_background = c.background == "textured";
  o.exposure_s = c.exposure_ms / 1000.0;
  o.calibration_motion_blur = false;
  if (!c.line_delay_us.empty()) {
    o.scene.line_delay_s.clear();
    for (double d : ParseNumbers(c.line_delay_us, "--line-delay-us",
                                 "a line delay in µs ≥ 0 (e.g. 30 or 30,0,30)", true)) {
      o.scene.line_delay_s.push_back(1e-6 * d);
    }
    if (o.scene.line_delay_s.size() > 1 &&
        static_cast<int>(o.scene.line_delay_s.size()) != o.scene.rig.cameras) {
      throw Error::Usage("--line-delay-us gives " + std::to_string(o.scene.line_delay_s.size()) +
                         " delays for " + std::to_string(o.scene.rig.cameras) + " cameras");
    }
  }
  o.encoding.codec = vision::ParseVideoCodec(c.codec);
  o.encoding.bitrate_bps = 1e6 * c.bitrate_mbps;
  for (const std::string& f : c.faults) o.scene.faults.push_back(synthetic::ParseFault(f));
  o.format = vision::ParseFootageFormat(c.format);
  o.render_footage = !c.no_footage;
  o.calibration_frame_step = std::max(1, static_cast<int>(std::lround(o.calibration_fps / 5.0)));
  for (const char* option : kSensorOptions) o.sensor.enabled |= c.Given(option);
  const synthetic::Realism realism = synthetic::ParseRealism(c.realism);
  if (realism != synthetic::Realism::kIdeal) {
    synthetic::SynthOptions preset = o;
    synthetic::ApplyRealism(realism, &preset);
    for (const PresetField& f : kPresetFields) {
      if (!c.Given(f.option)) f.take(o, preset);
    }
    o.sensor.enabled = true;
    o.calibration_motion_blur = true;  // the board is waved in front of real cameras
  }
  if (o.sensor.enabled && c.Given("--noise")) {
    throw Error::Usage(
        "--noise is the ideal images' Gaussian noise; with a sensor model (--realism lab, "
        "webcam or phone, or a sensor option) set --read-noise-e, --full-well-e and --gain");
  }
  for (std::size_t k = 0; k < o.scene.line_delay_s.size(); ++k) {
    const double fps = o.scene.camera_fps.empty() ? o.scene.fps : o.scene.camera_fps.at(k);
    const double readout = o.scene.line_delay_s[k] * o.scene.rig.height;
    if (readout > 1.0 / fps + 1e-12) {
      throw Error::Usage("--line-delay-us " + FormatNumber(1e6 * o.scene.line_delay_s[k]) +
                         " reads " + std::to_string(o.scene.rig.height) + " rows out in " +
                         FormatNumber(1e3 * readout) + " ms, longer than the frame interval (" +
                         FormatNumber(1e3 / fps) + " ms at " + FormatNumber(fps) +
                         " fps): lower it or --fps");
    }
  }
  if (o.format != vision::FootageFormat::kMp4 && !c.Given("--bitrate-mbps")) {
    o.encoding.bitrate_bps = 0.0;  // a preset's compression: for mp4 only (lossless otherwise)
  }
  if (o.encoding.bitrate_bps > 0.0 && o.format != vision::FootageFormat::kMp4) {
    throw Error::Usage("--bitrate-mbps needs --format mp4");
  }
  if (c.Given("--codec") && o.encoding.bitrate_bps == 0.0) {
    throw Error::Usage("--codec needs --bitrate-mbps");
  }
  if (c.board == "charuco") {
    o.board = synthetic::DefaultSynthCharucoBoard();
  } else if (c.board != "aprilgrid") {
    throw Error::Usage("--board must be aprilgrid or charuco");
  }
  o.board.inverted = c.inverted_board;
  skeleton::BuiltinModelOptions mo;
  mo.height_m = c.height;
  mo.tag_size_m = c.tag_size;
  const skeleton::Model model = skeleton::BuiltinLowerBodyModel(mo);
  Progress progress("synth: rendering", c.quiet);
  o.progress = [&](const std::string&, int done, int total) { progress.Update(done, total); };
  const synthetic::SynthReport r = synthetic::WriteSyntheticSession(model, o, c.out);
  if (o.render_footage) progress.Finish();
  if (!c.quiet) {
    std::cerr << "synth: " << r.cameras << " cameras, " << r.trial_frames << " trial frames (at "
              << o.scene.fps << " Hz) and " << r.calibration_frames
              << " calibration frames per camera, " << model.tags.size() << " tags; rendering "
              << r.render_seconds << " s, total " << r.total_seconds << " s\n"
              << "synth: wrote " << c.out << "/session.toml (world frame " << r.world_frame << ")\n"
              << "synth: realism " << c.realism << ": " << synthetic::DescribeImageFormation(o)
              << "\n";
    for (const std::string& w : r.warnings) std::cerr << "synth: warning: " << w << "\n";
  }
  return 0;
}

// The image-formation options: the preset and every parameter it sets.
void AddRealismOptions(CLI::App* cmd, SynthCli* opts) {
  cmd->add_option("--realism", opts->realism,
                  "Image formation preset: ideal (default; the renderer at its ideal), lab "
                  "(global shutter, 2 ms, H.264 8 Mbit/s), webcam (rolling shutter 30 us/row, "
                  "8 ms, H.264 2 Mbit/s, 30 fps) or phone (rolling shutter 25 us/row, 4 ms, "
                  "H.265 15 Mbit/s, 30 fps); options given alone override the preset")
      ->check(CLI::IsMember({"ideal", "lab", "webcam", "phone"}));
  cmd->add_option("--line-delay-us", opts->line_delay_us,
                  "Rolling shutter: time between the exposures of successive rows (us; one for "
                  "all cameras or one per camera, e.g. 30,0,30; 0 = global shutter)");
  cmd->add_option("--codec", opts->codec, "mp4 encoder with --bitrate-mbps: h264 or h265")
      ->check(CLI::IsMember({"h264", "h265"}));
  cmd->add_option("--bitrate-mbps", opts->bitrate_mbps,
                  "mp4 average bitrate (Mbit/s) through libx264/libx265 (0 = FFmpeg's default)")
      ->check(NumberWithin(0.0, 500.0));
  cmd->add_option("--f-number", opts->o.lens.f_number,
                  "Thin-lens defocus by depth: aperture f-number (0 = everything sharp)")
      ->check(NumberWithin(0.0, 64.0));
  cmd->add_option("--focus-m", opts->o.lens.focus_distance_m, "Focus distance (m)")
      ->check(NumberWithin(0.1, 1000.0));
  cmd->add_option("--pixel-pitch-um", opts->o.lens.pixel_pitch_um,
                  "Sensor pixel pitch (um; the focal length in metres for the defocus)")
      ->check(NumberWithin(0.5, 30.0));
  cmd->add_option("--vignetting", opts->o.lens.corner_illumination,
                  "Relative illumination at the image corners (0.2-1; 1 = none)")
      ->check(NumberWithin(0.2, 1.0));
  cmd->add_option("--full-well-e", opts->o.sensor.full_well_e,
                  "Sensor model: electrons at full scale (shot noise; 100-1e6)")
      ->check(NumberWithin(100.0, 1e6));
  cmd->add_option("--read-noise-e", opts->o.sensor.read_noise_e,
                  "Sensor model: read noise (electrons RMS)")
      ->check(NumberWithin(0.0, 100.0));
  cmd->add_option("--gain", opts->o.sensor.gain,
                  "Sensor model: analogue gain (1-64; less light, same level, more noise)")
      ->check(NumberWithin(1.0, 64.0));
  cmd->add_option("--adc-bits", opts->o.sensor.adc_bits, "Sensor model: ADC bits (8-12)")
      ->check(CLI::Range(8, 12));
  cmd->add_option("--flicker", opts->o.sensor.flicker_sigma,
                  "Sensor model: per-frame relative brightness change of auto exposure (0-0.5)")
      ->check(NumberWithin(0.0, 0.5));
}

}  // namespace

void RegisterSynth(CLI::App& app, Runner* runner) {
  auto opts = std::make_shared<SynthCli>();
  CLI::App* cmd = app.add_subcommand(
      "synth", "Render a synthetic capture session (footage, calibration, exact ground truth)");
  cmd->add_option("--out", opts->out, "Output folder")->required();
  cmd->add_option("--cameras", opts->o.scene.rig.cameras, "Number of cameras (1-16)")
      ->check(CLI::Range(1, 16));
  cmd->add_option("--resolution", opts->resolution, "Image size WIDTHxHEIGHT");
  cmd->add_option("--fps", opts->o.scene.fps, "Trial frame rate (Hz)")->check(PositiveNumber());
  cmd->add_option("--seconds", opts->o.scene.seconds, "Trial duration (s)")
      ->check(NumberWithin(0.01, 3600.0));
  cmd->add_option("--motion", opts->o.scene.motion, "walk or impact")
      ->check(CLI::IsMember({"walk", "impact"}));
  cmd->add_option("--noise", opts->o.render.noise_sigma_dn, "Photometric noise sigma (DN)")
      ->check(NonNegativeNumber());
  cmd->add_option("--blur", opts->o.render.blur_sigma_px, "Defocus blur sigma (px)")
      ->check(NonNegativeNumber());
  cmd->add_option("--format", opts->format,
                  "raw (uncompressed grey .mkv, fastest to read), ffv1 (lossless, ≈ 2.3× smaller), "
                  "mp4 or png")
      ->check(CLI::IsMember({"raw", "ffv1", "mp4", "png"}));
  cmd->add_option("--fault", opts->faults,
                  "Inject a fault, e.g. camera=2,rotate_deg=0.3 (repeatable; see README)");
  cmd->add_option("--seed", opts->o.scene.seed, "Random seed (same seed, same session)");
  cmd->add_option("--board", opts->board, "Calibration board: aprilgrid or charuco");
  cmd->add_flag("--inverted-board", opts->inverted_board,
                "Print the calibration board inverted (white on black; board.toml says so)");
  cmd->add_option("--tag-size", opts->tag_size, "Subject tag size (m)")->check(PositiveNumber());
  cmd->add_option("--print-scale", opts->o.scene.print_scale,
                  "Tags as printed: size over --tag-size (0.8-1.2, e.g. 0.97 for a printer's fit "
                  "to page); the session keeps --tag-size, the footage and truth the printed size")
      ->check(NumberWithin(0.8, 1.2));
  cmd->add_option("--tag-bend-radius", opts->o.scene.tag_bend_radius_m,
                  "Tags bent round their limbs: the limb radius (m; 0 = flat tags, e.g. 0.06 "
                  "on a shank); each tag wrapped along its segment's long axis; the session "
                  "keeps flat tags, the footage and truth the bent ones")
      ->check(NumberWithin(0.0, 10.0));
  cmd->add_option("--soft-tissue", opts->o.scene.soft_tissue,
                  "Soft-tissue artefact: tags move against their bones with the joint angles "
                  "and wobble after foot strikes (0 = rigid, 1 = typical walking: 5-10 mm on "
                  "the thigh; 0-5); the skin's landmarks in truth/landmarks_skin.c3d")
      ->check(NumberWithin(0.0, 5.0));
  cmd->add_option("--height", opts->height, "Subject height (m)")->check(NumberWithin(1.0, 2.3));
  cmd->add_option("--calibration-seconds", opts->o.calibration_seconds,
                  "Duration of the calibration sequence (s)")
      ->check(PositiveNumber());
  cmd->add_option("--calibration-fps", opts->o.calibration_fps,
                  "Frame rate of the calibration footage (Hz, default 5: stills); above 5 the "
                  "session's calibration frame_step keeps 5 views per second, e.g. 30 for "
                  "rolling-shutter estimation from video")
      ->check(NumberWithin(1.0, 240.0));
  cmd->add_flag("--no-footage", opts->no_footage, "Write session and truth only, no rendering");
  cmd->add_option(
      "--camera-fps", opts->camera_fps,
      "Per-camera trial frame rates, one per camera, e.g. 60,60,50,60 (default: --fps)");
  cmd->add_option("--background", opts->background,
                  "plain (uniform grey) or textured (random block walls 6 m around the volume)")
      ->check(CLI::IsMember({"plain", "textured"}));
  cmd->add_option("--exposure-ms", opts->exposure_ms,
                  "Exposure time for motion blur (ms, 0 = none; 5 sub-exposures)")
      ->check(NumberWithin(0.0, 1000.0));
  cmd->add_option("--supersampling", opts->o.render.supersampling,
                  "Anti-aliasing samples per pixel and axis (1-64)")
      ->check(CLI::Range(1, 64));
  cmd->add_flag("--no-bodies", opts->no_bodies,
                "Do not draw segment bodies (tags float in space; only tags occlude tags)");
  cmd->add_option("--volume", opts->volume,
                  "Capture volume XxZ on the floor (m); cameras stand around it (default 4x3)");
  cmd->add_option("--walk-speed", opts->o.scene.walk.speed_m_s,
                  "Walking speed along X (m/s; 0 = walking in place, as on a treadmill)")
      ->check(NumberWithin(0.0, 3.0));
  cmd->add_option("--fov", opts->o.scene.rig.horizontal_fov_deg,
                  "Horizontal field of view of the cameras (degrees)")
      ->check(NumberWithin(20.0, 120.0));
  cmd->add_option("--camera-distance", opts->o.scene.rig.distance_margin_m,
                  "Distance of the cameras outside the volume's edges (m, default 1)")
      ->check(NumberWithin(0.2, 20.0));
  cmd->add_option("--camera-arc", opts->o.scene.rig.arc_deg,
                  "Cameras evenly over this arc (degrees) beside the walking line instead of "
                  "all round (360)")
      ->check(NumberWithin(1.0, 360.0));
  cmd->add_option("--camera-arc-centre", opts->o.scene.rig.arc_centre_deg,
                  "Azimuth of the camera arc's centre (degrees from beside the walking line "
                  "towards ahead of the subject; default 0 = beside, 90 = in front)")
      ->check(NumberWithin(-360.0, 360.0));
  cmd->add_option("--camera-height", opts->o.scene.rig.camera_height_m,
                  "Height of the cameras above the floor (m, default 2.2)")
      ->check(NumberWithin(0.2, 10.0));
  AddRealismOptions(cmd, opts.get());
  AddThreadsOption(cmd, &opts->o.threads);
  AddQuietFlag(cmd, &opts->quiet, "No progress output");
  opts->command = cmd;
  cmd->callback([runner, opts]() { *runner = [opts]() { return RunSynth(*opts); }; });
}

}  // namespace kt::app
