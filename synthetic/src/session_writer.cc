#include "kinetrace/synthetic/session_writer.h"

#include <unistd.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <sstream>

#include "kinetrace/calib/detection.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/interrupt_cleanup.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/parallel.h"
#include "kinetrace/core/rotation.h"
#include "kinetrace/core/session.h"
#include "kinetrace/synthetic/board_texture.h"
#include "kinetrace/synthetic/image_formation.h"
#include "kinetrace/synthetic/tag_texture.h"
#include "kinetrace/vision/footage.h"

namespace kt::synthetic {
namespace fs = std::filesystem;
namespace {

constexpr double kPi = std::numbers::pi;
// Fraction of the waving part of the calibration sequence spent on the loop through the
// volume; the rest goes up to each camera in turn (CalibrationBoardPose).
constexpr double kVolumePhase = 0.5;

std::uint64_t Mix(std::uint64_t a, std::uint64_t b) {
  std::uint64_t x = a * 0x9E3779B97F4A7C15ull ^ (b + 0x632BE59BD9B4E019ull + (a << 6) + (a >> 2));
  x ^= x >> 31;
  x *= 0xBF58476D1CE4E5B9ull;
  x ^= x >> 27;
  return x;
}

// The objects of camera `camera` in trial frame `frame`: the backdrop, every segment body and
// every non-occluded tag.
std::vector<PlanarObject> TrialObjects(const Scene& scene, const std::vector<TagPattern>& patterns,
                                       const std::vector<PlanarObject>& backdrop, int camera,
                                       int frame, double time_shift_s = 0.0) {
  std::vector<PlanarObject> objects = backdrop;
  for (PlanarObject& b : BodyObjects(scene, camera, frame, time_shift_s)) {
    objects.push_back(std::move(b));
  }
  for (const TagView& v : TagViews(scene, camera, frame, time_shift_s)) {
    if (v.occluded) continue;
    objects.push_back(
        MakeTagObject(patterns[v.tag], v.size_m, v.pose.rotation, v.pose.translation));
    objects.back().bend = v.bend;
  }
  return objects;
}

}  // namespace

calib::Board DefaultSynthBoard() {
  calib::Board b;
  b.type = calib::Board::Type::kAprilGrid;
  b.rows = 6;
  b.cols = 5;
  b.tag_size_m = 0.11;
  b.tag_spacing = 0.3;
  b.first_id = 100;
  return b;
}

calib::Board DefaultSynthCharucoBoard() { return calib::CharucoBoard(7, 5, 0.12, 0.09); }

SynthOptions DemoLabOptions(int cameras, int width, int height, double seconds,
                            std::uint64_t seed) {
  SynthOptions o;
  o.scene.rig.cameras = cameras;
  o.scene.rig.width = width;
  o.scene.rig.height = height;
  o.scene.rig.volume_x_m = 1.5;
  o.scene.rig.volume_z_m = 1.5;
  o.scene.rig.seed = seed;
  o.scene.seconds = seconds;
  o.scene.seed = seed;
  o.scene.walk.speed_m_s = 0.0;
  o.scene.walk.start_x_m = 0.0;
  o.calibration_camera_turns = true;
  o.calibration_seconds = 24.0;
  return o;
}

std::vector<PlanarObject> TexturedBackdrop(std::uint64_t seed) {
  constexpr double kDistance = 6.0, kHeight = 4.0, kCell = 0.2;
  constexpr int kCols = 60, kRows = 20;  // 12 m × 4 m
  std::vector<PlanarObject> walls;
  for (int k = 0; k < 4; ++k) {
    // Wall k faces the origin from azimuth k·90° (0: the −Z wall). Plane frame: y down, z away
    // from the origin (into the wall), x = y × z.
    const Eigen::Matrix3d turn =
        Eigen::AngleAxisd(0.5 * kPi * k, Eigen::Vector3d::UnitY()).toRotationMatrix();
    Eigen::Matrix3d r;
    r.col(0) = Eigen::Vector3d::UnitX();
    r.col(1) = -Eigen::Vector3d::UnitY();
    r.col(2) = -Eigen::Vector3d::UnitZ();
    walls.push_back(MakeRandomBlockWall(
        turn * r, turn * Eigen::Vector3d(0.0, 0.5 * kHeight, -kDistance), kCols, kRows, kCell,
        40.0f, 220.0f, Mix(seed ^ 0xBAC4D809ull, static_cast<std::uint64_t>(k))));
  }
  // The floor, 1 cm below y = 0 so that the calibration board lying at y = 0 stays in front.
  Eigen::Matrix3d floor;
  floor.col(0) = Eigen::Vector3d::UnitX();
  floor.col(1) = Eigen::Vector3d::UnitZ();
  floor.col(2) = -Eigen::Vector3d::UnitY();  // into the floor, seen from above
  walls.push_back(MakeRandomBlockWall(floor, Eigen::Vector3d(0.0, -0.01, 0.0), kCols, kCols, kCell,
                                      40.0f, 220.0f, Mix(seed ^ 0xBAC4D809ull, 4)));
  return walls;
}

RenderOptions DefaultSynthRender() {
  RenderOptions r;
  r.supersampling = 4;
  r.blur_sigma_px = 0.8;
  r.noise_sigma_dn = 2.0;
  r.background_dn = 180.0f;
  return r;
}

skeleton::RigidTransform CalibrationBoardPose(const calib::Board& board, const Rig& rig, double t,
                                              double duration_s) {
  const double w = board.Width(), h = board.Height();
  skeleton::RigidTransform pose;
  if (t >= 0.85 * duration_s) {
    // Flat on the floor, face up: x = world X, y = world Z, z = −world Y; origin at the world
    // origin.
    pose.rotation << 1, 0, 0, 0, 0, -1, 0, 1, 0;
    pose.translation.setZero();
    return pose;
  }
  const double u = t / (0.85 * duration_s);
  if (u >= kVolumePhase && !rig.empty()) {
    // Up to each camera in turn (rig order): the board faces it from a distance at which it
    // spans about half the image height, and its centre runs once round the image close to the
    // borders (corners included), tilting ±45° about two axes and rolling ±20°.
    const double s = (u - kVolumePhase) / (1.0 - kVolumePhase) * static_cast<double>(rig.size());
    const int k = std::min(static_cast<int>(std::floor(s)), static_cast<int>(rig.size()) - 1);
    const double v = s - k;  // 0 … 1 within camera k's turn
    const Camera& cam = rig.camera(k);
    Eigen::Vector3d mean_centre = Eigen::Vector3d::Zero();
    for (const Camera& c : rig.cameras())
      mean_centre += c.Centre() / static_cast<double>(rig.size());
    const double extent = std::max(w, h);
    double depth = cam.fy() * extent / (0.5 * cam.height());
    if (rig.size() > 1) depth = std::min(depth, 0.8 * (cam.Centre() - mean_centre).norm());
    const double theta = 2.0 * kPi * v + 0.25 * kPi;
    auto squircle = [](double c) { return std::copysign(std::pow(std::abs(c), 0.3), c); };
    const double half_w = 0.5 * cam.fx() * w / depth, half_h = 0.5 * cam.fy() * h / depth;
    const Eigen::Vector2d pixel(
        cam.cx() + squircle(std::cos(theta)) * std::max(0.0, 0.5 * cam.width() - 0.9 * half_w),
        cam.cy() + squircle(std::sin(theta)) * std::max(0.0, 0.5 * cam.height() - 0.9 * half_h));
    const Eigen::Vector3d ray((pixel.x() - cam.cx()) / cam.fx(), (pixel.y() - cam.cy()) / cam.fy(),
                              1.0);
    const Eigen::Vector3d centre_cam = depth * ray;
    // Board axes in the camera frame: z along the ray (away from the camera, so the printed
    // side −z faces it), then tilted and rolled.
    const Eigen::Vector3d z0 = ray.normalized();
    const Eigen::Vector3d x0 = Eigen::Vector3d::UnitY().cross(z0).normalized();
    Eigen::Matrix3d facing;
    facing.col(0) = x0;
    facing.col(1) = z0.cross(x0);
    facing.col(2) = z0;
    const double tilt_x = 45.0 * std::sin(2.0 * theta + 0.7) * kPi / 180.0;
    const double tilt_y = 45.0 * std::cos(3.0 * theta) * kPi / 180.0;
    const double roll = 20.0 * std::sin(5.0 * theta) * kPi / 180.0;
    const Eigen::Matrix3d cam_from_board =
        facing * (Eigen::AngleAxisd(tilt_y, Eigen::Vector3d::UnitY()) *
                  Eigen::AngleAxisd(tilt_x, Eigen::Vector3d::UnitX()) *
                  Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()))
                     .toRotationMatrix();
    pose.rotation = cam.rotation().transpose() * cam_from_board;
    const Eigen::Vector3d centre = cam.rotation().transpose() * (centre_cam - cam.translation());
    pose.translation = centre - pose.rotation * Eigen::Vector3d(0.5 * w, 0.5 * h, 0.0);
    return pose;
  }
  const double uv = rig.empty() ? u : u / kVolumePhase;  // 0 … 1 over the volume loop
  const Eigen::Vector3d centre(0.5 * std::cos(4 * kPi * uv), 1.15 + 0.35 * std::sin(6 * kPi * uv),
                               0.4 * std::sin(4 * kPi * uv));
  const double yaw = 2 * kPi * uv;
  const double pitch = (15.0 + 20.0 * std::sin(10 * kPi * uv)) * kPi / 180.0;  // tilt upwards
  const double roll = 20.0 * std::sin(6 * kPi * uv + 1.0) * kPi / 180.0;
  // Front normal f: azimuth `yaw` (same convention as the rig: (sin, ·, cos)), tilted up.
  const Eigen::Vector3d f(std::sin(yaw) * std::cos(pitch), std::sin(pitch),
                          std::cos(yaw) * std::cos(pitch));
  const Eigen::Vector3d z = -f;
  const Eigen::Vector3d x0 = z.cross(Eigen::Vector3d::UnitY()).normalized();
  const Eigen::Vector3d y0 = z.cross(x0);
  const Eigen::Vector3d x = std::cos(roll) * x0 + std::sin(roll) * y0;
  const Eigen::Vector3d y = z.cross(x);
  pose.rotation.col(0) = x;
  pose.rotation.col(1) = y;
  pose.rotation.col(2) = z;
  pose.translation = centre - pose.rotation * Eigen::Vector3d(0.5 * w, 0.5 * h, 0.0);
  return pose;
}

namespace {

// Throws kt::Error (usage) on a bad board, calibration timing, or a tag id shared by the
// subject and the board.
void CheckSynthOptions(const skeleton::Model& model, const SynthOptions& o) {
  o.board.Validate("synthetic board");
  if (!(o.calibration_seconds > 0.0) || !(o.calibration_fps > 0.0)) {
    throw Error::Usage("synth: calibration seconds and fps must be positive");
  }
  for (const auto& tag : model.tags) {
    for (const auto& m : o.board.Markers()) {
      if (m.id == tag.id && o.board.type == calib::Board::Type::kAprilGrid) {
        throw Error::Usage("synth: tag id " + std::to_string(tag.id) +
                           " is used by both the subject and the board");
      }
    }
  }
}

// Throws kt::Error (usage) on an exposure outside 0 s … the frame interval of any camera, or
// a sub-exposure count outside 1–64.
void CheckExposure(const SynthOptions& o, const Scene& scene) {
  ValidateLens(o.lens);
  ValidateSensor(o.sensor);
  if (!(o.exposure_s >= 0.0) || o.exposure_samples < 1 || o.exposure_samples > 64) {
    throw Error::Usage("synth: exposure must be ≥ 0 s with 1–64 sub-exposures");
  }
  for (std::size_t c = 0; c < scene.camera_fps.size(); ++c) {
    if (o.exposure_s > 1.0 / scene.camera_fps[c] + 1e-12) {
      throw Error::Usage("synth: exposure of " + FormatNumber(1000.0 * o.exposure_s) +
                         " ms is longer than the frame interval of camera " + std::to_string(c));
    }
  }
}

// The exposure time (s) of camera c's calibration frame f on the board's clock: its calibration
// recording's start plus f over its actual rate (the faults calibration_start_offset_s,
// fps_actual, drift_ppm); f / calibration_fps without them.
double CalibrationFrameTime(const SynthOptions& o, const Scene& scene, int c, int f) {
  return scene.calibration_start_s[c] + f / (o.calibration_fps * scene.clock_rate[c]);
}

// Camera c's number of calibration frames: its recording stops with camera 0's, whose has
// `cal_frames`.
int CalibrationFrames(const SynthOptions& o, const Scene& scene, int c, int cal_frames) {
  if (c == 0) return cal_frames;
  const double end = CalibrationFrameTime(o, scene, 0, cal_frames);
  const double span =
      (end - scene.calibration_start_s[c]) * o.calibration_fps * scene.clock_rate[c];
  return std::max(0, static_cast<int>(std::floor(span + 1e-9)));
}

// Board poses of the calibration sequence (truth), also written to truth/board_poses.csv.
std::vector<skeleton::RigidTransform> CalibrationBoardPoses(const SynthOptions& o,
                                                            const Scene& scene,
                                                            const fs::path& root, int cal_frames) {
  std::vector<skeleton::RigidTransform> board_poses(cal_frames);
  {
    std::ostringstream os;
    os.precision(17);
    os << "frame,t,rx,ry,rz,tx,ty,tz\n";
    for (int f = 0; f < cal_frames; ++f) {
      const double t = CalibrationFrameTime(o, scene, 0, f);
      board_poses[f] = CalibrationBoardPose(
          o.board, o.calibration_camera_turns ? scene.true_rig : Rig(), t, o.calibration_seconds);
      const Eigen::Vector3d r = RodriguesFromRotation(board_poses[f].rotation);
      const Eigen::Vector3d& p = board_poses[f].translation;
      os << f << ',' << t << ',' << r.x() << ',' << r.y() << ',' << r.z() << ',' << p.x() << ','
         << p.y() << ',' << p.z() << '\n';
    }
    WriteFileAtomically((root / "truth" / "board_poses.csv").string(), os.str());
  }
  return board_poses;
}

// Writes session.toml: cameras, footage paths, the world frame (the board lying on the floor in
// frame `floor_frame`) and the subject's tags ([reconstruct] bent_tags when the scene bends them).
void WriteSessionFile(const skeleton::Model& model, const SynthOptions& o, const Scene& scene,
                      const fs::path& root, int floor_frame, int cal_frames) {
  const int nc = static_cast<int>(scene.true_rig.size());
  Session s;
  s.name = "synthetic " + scene.motion.name;
  s.fps = scene.fps;
  s.calibration_file = (root / "calibration_claimed.toml").string();
  s.board_file = (root / "board.toml").string();
  s.world_frame = "board:" + std::to_string(std::min(floor_frame, cal_frames - 1));
  s.calibration_frame_step = o.calibration_frame_step;
  for (int c = 0; c < nc; ++c) {
    SessionCamera sc;
    sc.name = scene.true_rig.camera(c).name();
    const std::string stem = "cam_" + std::to_string(c);
    sc.trial = vision::FootagePath((root / "trial" / stem).string(), o.format);
    if (o.render_calibration) {
      sc.calibration = vision::FootagePath((root / "calibration" / stem).string(), o.format);
    }
    s.cameras.push_back(sc);
  }
  if (!model.tags.empty()) {
    s.tag_size_m = model.tags.front().size_m;
    for (const auto& tag : model.tags) {
      if (tag.size_m != s.tag_size_m) {
        throw Error::Usage("synth: the session format needs one tag size for all subject tags");
      }
      s.tags.push_back({tag.id, model.segments[tag.segment].name});
    }
  }
  s.model_builtin = "lower_body";
  // Tags bent round the segments in the footage: a lab that sticks its tags on limbs says so.
  s.reconstruct_bent_tags = o.scene.tag_bend_radius_m > 0.0;
  WriteSessionToml(s, (root / "session.toml").string());
}

// One frame as the camera records it: the exposure's radiance (sub-exposures, rolling shutter),
// then the lens (defocus by depth, vignetting) and the sensor — or, without lens effects and
// sensor model, the renderer's blur and Gaussian noise (the ideal images).
GrayImage FormImage(const SynthOptions& o, const Renderer& renderer, const SceneAtTime& scene_at,
                    const ExposureTiming& timing, std::uint64_t seed, StillLayer* still) {
  RenderOptions ro = o.render;
  ro.threads = 1;
  ro.seed = seed;
  FloatImage radiance = renderer.RenderExposure(scene_at, timing, ro, still);
  const bool lens = o.lens.defocus() || o.lens.corner_illumination < 1.0;
  if (!lens && !o.sensor.enabled) return FinishImage(radiance, ro);
  FloatImage depth;
  // Depth on a 4-pixel grid: the defocus σ changes little within 4 pixels except at depth edges.
  if (o.lens.defocus()) depth = renderer.RenderDepth(scene_at(timing.time_s), 4);
  radiance = ApplyLens(radiance, depth, renderer.camera(), o.lens, ro.blur_sigma_px, 1);
  if (!o.sensor.enabled) {
    ro.blur_sigma_px = 0.0;
    return FinishImage(radiance, ro);
  }
  return SenseImage(radiance, o.sensor, FlickerFactor(o.sensor, seed), seed, 1);
}

// Renders and writes the trial footage of camera `c` (counting frames in `done`).
void RenderTrialFootage(const SynthOptions& o, const Scene& scene,
                        const std::vector<TagPattern>& patterns,
                        const std::vector<PlanarObject>& backdrop, const fs::path& root, long c,
                        const Camera& cam, const Renderer& renderer, std::atomic<int>& done) {
  const std::string stem = "cam_" + std::to_string(c);
  vision::FrameWriter writer(vision::FootagePath((root / "trial" / stem).string(), o.format),
                             o.format, cam.width(), cam.height(), scene.camera_fps[c], o.encoding);
  StillLayer still;  // the room, rendered once
  for (int f = 0; f < scene.CameraFrames(c); ++f) {
    ExposureTiming timing;
    timing.time_s = scene.CaptureTime(static_cast<int>(c), f);
    timing.exposure_s = o.exposure_samples > 1 ? o.exposure_s : 0.0;
    timing.exposure_samples = o.exposure_samples;
    timing.line_delay_s = scene.line_delay_s[c];
    const SceneAtTime scene_at = [&](double t) {
      return TrialObjects(scene, patterns, backdrop, static_cast<int>(c), f, t - timing.time_s);
    };
    const GrayImage img = FormImage(o, renderer, scene_at, timing,
                                    Mix(Mix(scene.seed, static_cast<std::uint64_t>(c)), f), &still);
    writer.Write(img.pixels.data(), img.width, img.height);
    ++done;
  }
  writer.Close();
}

// The sub-exposures that resolve the board's motion in camera `cam` during the exposure centred
// on `t`: one per half pixel that a board corner's image travels, plus one (at most
// o.exposure_samples). The board moves slowly for most of the sequence; this keeps its blur
// sampled as finely as a moving tag's at a fraction of the cost.
int CalibrationSubExposures(const SynthOptions& o, const Scene& scene,
                            const PlanarObject& board_object, const Camera& cam, double t) {
  const Rig& rig = o.calibration_camera_turns ? scene.true_rig : Rig();
  const PlaneExtent e = ExtentOf(board_object);
  const skeleton::RigidTransform a =
      CalibrationBoardPose(o.board, rig, t - 0.5 * o.exposure_s, o.calibration_seconds);
  const skeleton::RigidTransform b =
      CalibrationBoardPose(o.board, rig, t + 0.5 * o.exposure_s, o.calibration_seconds);
  double travel = 0.0;
  for (double x : {e.x_min, e.x_max}) {
    for (double y : {e.y_min, e.y_max}) {
      const Eigen::Vector3d corner(x, y, 0.0);
      const auto pa = cam.Project(a.rotation * corner + a.translation);
      const auto pb = cam.Project(b.rotation * corner + b.translation);
      if (!pa || !pb) return o.exposure_samples;
      travel = std::max(travel, (*pa - *pb).norm());
    }
  }
  return std::clamp(1 + static_cast<int>(std::ceil(travel / 0.5)), 1, o.exposure_samples);
}

// Renders and writes the calibration footage (the board on its path, `board_poses` at camera 0's
// frame times) of camera `c` (counting frames in `done`).
void RenderCalibrationFootage(const SynthOptions& o, const Scene& scene,
                              const PlanarObject& board_object,
                              const std::vector<PlanarObject>& backdrop,
                              const std::vector<skeleton::RigidTransform>& board_poses,
                              const fs::path& root, long c, int cal_frames, const Camera& cam,
                              const Renderer& renderer, std::atomic<int>& done) {
  const std::string stem = "cam_" + std::to_string(c);
  vision::FrameWriter writer(vision::FootagePath((root / "calibration" / stem).string(), o.format),
                             o.format, cam.width(), cam.height(), o.calibration_fps, o.encoding);
  StillLayer still;  // the room, rendered once
  const int frames = CalibrationFrames(o, scene, static_cast<int>(c), cal_frames);
  for (int f = 0; f < frames; ++f) {
    ExposureTiming timing;
    timing.time_s = CalibrationFrameTime(o, scene, static_cast<int>(c), f);
    if (o.calibration_motion_blur && o.exposure_samples > 1 && o.exposure_s > 0.0) {
      timing.exposure_s = o.exposure_s;
      timing.exposure_samples = CalibrationSubExposures(o, scene, board_object, cam, timing.time_s);
    }
    timing.line_delay_s = scene.line_delay_s[c];
    const SceneAtTime scene_at = [&](double t) {
      PlanarObject b = board_object;
      const skeleton::RigidTransform pose =
          t == timing.time_s && c == 0
              ? board_poses[f]
              : CalibrationBoardPose(o.board, o.calibration_camera_turns ? scene.true_rig : Rig(),
                                     t, o.calibration_seconds);
      b.rotation = pose.rotation;
      b.translation = pose.translation;
      std::vector<PlanarObject> objects = backdrop;
      objects.push_back(std::move(b));
      return objects;
    };
    const GrayImage img =
        FormImage(o, renderer, scene_at, timing,
                  Mix(Mix(scene.seed ^ 0xC0FFEEull, static_cast<std::uint64_t>(c)), f), &still);
    writer.Write(img.pixels.data(), img.width, img.height);
    ++done;
  }
  writer.Close();
}

// Renders the footage of every camera (cameras in parallel) into `root`; returns the seconds
// taken. Throws kt::Error (I/O, naming `dir`) when rendering fails.
double RenderFootage(const SynthOptions& o, const Scene& scene, const fs::path& root,
                     const std::string& dir, int cal_frames,
                     const std::vector<skeleton::RigidTransform>& board_poses) {
  const int nc = static_cast<int>(scene.true_rig.size());
  const auto r0 = std::chrono::steady_clock::now();
  std::vector<TagPattern> patterns;
  for (const auto& tag : scene.model.tags) patterns.push_back(MakeTagPattern(tag.family, tag.id));
  const PlanarObject board_object =
      MakeBoardObject(o.board, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  const std::vector<PlanarObject> backdrop =
      o.textured_background ? TexturedBackdrop(scene.seed) : std::vector<PlanarObject>{};
  int total = 0;
  for (int c = 0; c < nc; ++c) {
    total += scene.CameraFrames(c) +
             (o.render_calibration ? CalibrationFrames(o, scene, c, cal_frames) : 0);
  }
  std::atomic<int> done{0};
  ParallelForOptions parallel;
  parallel.threads = o.threads;
  parallel.poll_ms = 200;
  if (o.progress) parallel.poll = [&]() { o.progress("render", done.load(), total); };
  try {
    ParallelFor(nc, parallel, [&](long first, long last) {
      for (long c = first; c < last; ++c) {
        const Camera& cam = scene.true_rig.camera(c);
        const Renderer renderer(cam, 1);
        RenderTrialFootage(o, scene, patterns, backdrop, root, c, cam, renderer, done);
        if (o.render_calibration) {
          RenderCalibrationFootage(o, scene, board_object, backdrop, board_poses, root, c,
                                   cal_frames, cam, renderer, done);
        }
      }
    });
  } catch (const std::exception& e) {
    throw Error::Io(dir, std::string("rendering failed: ") + e.what());
  }
  if (o.progress) o.progress("render", total, total);
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - r0).count();
}

// The world frame as the written footage shows it: among up to 3 frames of the span in which the
// board lies on the floor (floor_frame … cal_frames − 1, the first of them first, then evenly
// spaced), the first in which every camera detects the board (as calibrate searches its world
// frame: as it is, else enlarged), else the one in which the most do
// (the earliest of those). `floor_frame` when no camera detects it there (a warning) or when no
// calibration footage was rendered.
int DetectedFloorFrame(const SynthOptions& o, const fs::path& root, int floor_frame, int cal_frames,
                       int cameras, std::vector<std::string>* warnings) {
  if (!o.render_footage || !o.render_calibration || floor_frame >= cal_frames) return floor_frame;
  const int span = cal_frames - floor_frame;
  const int candidates = std::min(span, 3);
  std::vector<int> seen(candidates, 0);  // cameras detecting the board in each candidate
  std::vector<int> frames(candidates);
  for (int k = 0; k < candidates; ++k) frames[k] = floor_frame + k * span / candidates;
  for (int c = 0; c < cameras; ++c) {
    const std::string stem = "cam_" + std::to_string(c);
    vision::FrameReader reader(
        vision::FootagePath((root / "calibration" / stem).string(), o.format));
    vision::Frame frame;
    for (int k = 0; k < candidates; ++k) {
      reader.SeekTo(frames[k]);
      if (!reader.Next(&frame)) continue;
      // As calibrate searches the world frame: as it is, else enlarged.
      if (calib::DetectBoard(o.board, frame) ||
          calib::DetectBoardEnlarged(o.board, frame.pixels.data(), frame.width, frame.height,
                                     frame.width)) {
        ++seen[k];
      }
    }
  }
  int best = 0;
  for (int k = 0; k < candidates; ++k) {
    if (seen[k] == cameras) return frames[k];
    if (seen[k] > seen[best]) best = k;
  }
  if (seen[best] == 0) {
    warnings->push_back("no camera detects the board lying on the floor (calibration frames " +
                        std::to_string(floor_frame) + "–" + std::to_string(cal_frames - 1) +
                        "): calibrate with world_frame = \"camera:0\"");
    return floor_frame;
  }
  if (seen[best] < cameras) {
    warnings->push_back("the board lying on the floor is detected by " +
                        std::to_string(seen[best]) + " of " + std::to_string(cameras) +
                        " cameras in the world frame board:" + std::to_string(frames[best]));
  }
  return frames[best];
}

// Writes the whole session into `root` (a fresh folder).
SynthReport WriteSessionInto(const skeleton::Model& model, const SynthOptions& o,
                             const Scene& scene, const fs::path& root) {
  const std::string dir = root.string();
  std::error_code ec;
  fs::create_directories(root / "trial", ec);
  if (!ec) fs::create_directories(root / "calibration", ec);
  if (ec) throw Error::Io(dir, "cannot create the session folder: " + ec.message());
  WriteSceneTruth(scene, dir);
  calib::WriteBoardToml(o.board, (root / "board.toml").string());

  const int nc = static_cast<int>(scene.true_rig.size());
  const int cal_frames =
      std::max(2, static_cast<int>(std::floor(o.calibration_seconds * o.calibration_fps + 1e-9)));
  const std::vector<skeleton::RigidTransform> board_poses =
      CalibrationBoardPoses(o, scene, root, cal_frames);
  int floor_frame = 0;
  while (floor_frame < cal_frames &&
         floor_frame / o.calibration_fps < 0.85 * o.calibration_seconds) {
    ++floor_frame;
  }
  SynthReport report;
  report.cameras = nc;
  report.trial_frames = scene.num_frames;
  for (int c = 0; c < nc; ++c) report.camera_trial_frames.push_back(scene.CameraFrames(c));
  report.calibration_frames = o.render_calibration ? cal_frames : 0;
  if (o.render_footage) {
    report.render_seconds = RenderFootage(o, scene, root, dir, cal_frames, board_poses);
  }
  floor_frame = DetectedFloorFrame(o, root, floor_frame, cal_frames, nc, &report.warnings);
  WriteSessionFile(model, o, scene, root, floor_frame, cal_frames);
  report.world_frame = "board:" + std::to_string(std::min(floor_frame, cal_frames - 1));
  return report;
}

// The folder the session is written into before it is moved to `root`: inside `root` when it
// exists (the same file system, whatever the parent allows), else beside it.
fs::path StagingFolder(const fs::path& root) {
  const std::string name = ".synth-" + std::to_string(::getpid());
  std::error_code ec;
  if (fs::is_directory(root, ec)) return root / name;
  return root.parent_path() / ("." + root.filename().string() + name);
}

// `e` with every mention of the staging folder replaced by the session folder.
Error Renamed(const Error& e, const fs::path& staging, const fs::path& root) {
  auto fix = [&](std::string text) {
    const std::string from = staging.string(), to = root.string();
    for (std::size_t at = text.find(from); at != std::string::npos;
         at = text.find(from, at + to.size())) {
      text.replace(at, from.size(), to);
    }
    return text;
  };
  return Error(e.kind(), fix(e.message()), fix(e.file()), e.byte_offset(), e.line());
}

// Moves the session in `staging` to `root` with interrupts deferred: one rename when `root` does
// not exist; otherwise each entry of `staging` replaces the entry of the same name in `root`
// (entries synth does not write stay). Throws kt::Error (kIo) when a rename fails, after putting
// back what was moved.
void CommitSession(const fs::path& staging, const fs::path& root) {
  const InterruptDeferral deferral;
  InterruptPoint("synth:commit");
  std::error_code ec;
  if (!fs::is_directory(root, ec)) {
    fs::rename(staging, root, ec);
    if (ec) throw Error::Io(root.string(), "cannot move the session into place: " + ec.message());
    return;
  }
  const fs::path old = staging.string() + ".old";
  fs::create_directories(old, ec);
  std::vector<std::string> names;
  for (fs::directory_iterator it(staging, ec), end; !ec && it != end; it.increment(ec)) {
    names.push_back(it->path().filename().string());
  }
  std::vector<std::string> moved_aside, moved_in;
  auto undo = [&]() {
    std::error_code ignored;
    for (const std::string& n : moved_in) fs::rename(root / n, staging / n, ignored);
    for (const std::string& n : moved_aside) fs::rename(old / n, root / n, ignored);
    fs::remove_all(old, ignored);
  };
  for (const std::string& n : names) {
    std::error_code missing;
    if (!fs::exists(fs::symlink_status(root / n, missing))) continue;
    fs::rename(root / n, old / n, ec);
    if (ec) break;
    moved_aside.push_back(n);
  }
  for (std::size_t i = 0; !ec && i < names.size(); ++i) {
    fs::rename(staging / names[i], root / names[i], ec);
    if (!ec) moved_in.push_back(names[i]);
  }
  if (ec) {
    const std::string why = ec.message();
    undo();
    throw Error::Io(root.string(), "cannot move the session into place: " + why);
  }
  fs::remove_all(old, ec);
  fs::remove_all(staging, ec);
}

}  // namespace

SynthReport WriteSyntheticSession(const skeleton::Model& model, const SynthOptions& o,
                                  const std::string& dir) {
  const auto t0 = std::chrono::steady_clock::now();
  CheckSynthOptions(model, o);
  const Scene scene = GenerateScene(model, o.scene);
  CheckExposure(o, scene);
  const fs::path root = fs::absolute(fs::path(dir)).lexically_normal();
  const fs::path clean = root.has_filename() ? root : root.parent_path();
  std::error_code ec;
  if (fs::exists(clean, ec) && !fs::is_directory(clean, ec)) {
    throw Error::Io(dir, "exists and is not a folder");
  }
  const fs::path staging = StagingFolder(clean);
  fs::remove_all(staging, ec);
  const ScopedTemporaryFile registered(staging.string(), TemporaryKind::kFolder);
  SynthReport report;
  try {
    report = WriteSessionInto(model, o, scene, staging);
    InterruptPoint("synth:written");
    CommitSession(staging, clean);
  } catch (const Error& e) {
    fs::remove_all(staging, ec);
    throw Renamed(e, staging, clean);
  } catch (...) {
    fs::remove_all(staging, ec);
    throw;
  }
  report.total_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return report;
}

}  // namespace kt::synthetic
