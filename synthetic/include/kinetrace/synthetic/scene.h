// A synthetic capture session with exact ground truth: a rig, a subject (model + motion)
// carrying tags, the cameras' timing, and the injected faults — everything needed to render
// footage and to score every later stage against truth.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "kinetrace/core/rig.h"
#include "kinetrace/skeleton/model.h"
#include "kinetrace/synthetic/bodies.h"
#include "kinetrace/synthetic/faults.h"
#include "kinetrace/synthetic/motion.h"
#include "kinetrace/synthetic/rig_generator.h"

namespace kt::synthetic {

struct SceneOptions {
  RigOptions rig;
  double fps = 60.0;  // nominal trial rate: truth landmarks, derivatives and coordinates
  // Per-camera trial frame rates (Hz), one per rig camera; empty: every camera runs at `fps`.
  // Camera c records floor(seconds·camera_fps[c]) frames, frame k exposed at k/camera_fps[c].
  std::vector<double> camera_fps;
  // Rolling shutter (see ExposureTiming): per-camera line delay (s per row); empty: global
  // shutters, one value: every camera, else one per camera. A camera's readout (delay × rows)
  // is at most its frame interval.
  std::vector<double> line_delay_s;
  double seconds = 3.0;
  // The tags as printed: their size over the nominal one the model (and the session) gives, e.g.
  // 0.97 for a printer's "fit to page" (0.8–1.2). The scene's model, footage and truth carry the
  // printed size; the session file keeps the nominal one.
  double print_scale = 1.0;
  // Soft-tissue artefact: each tag moves against its bone as the skin does, by a translation that
  // is a linear function of the joint angles of its segment's joint and of its child segments'
  // joints (relative to the first frame): per rotational coordinate a random direction
  // (deterministic for the seed) of soft_tissue × 8 mm per radian shared by the segment's tags
  // (the cluster's rigid part) plus soft_tissue × 2 mm per radian of the tag's own, each along
  // the skin (the part along the tag's normal removed) (0 = tags rigid on their bones; 1 gives a
  // few millimetres, up to about 1 cm, in walking). Impacts add a wobble: after every foot
  // strike (Scene::foot_strikes) the tags of the struck leg (the segments between the foot and the
  // root, neither included) oscillate along the skin, damped — per segment a frequency of
  // 12–18 Hz and a decay time of 60 ms, a peak of soft_tissue × 3 mm (random directions shared by
  // the segment's tags, plus a third of that of the tag's own). The truth's landmarks stay
  // bone-fixed; the skin's are written separately (truth/landmarks_skin.c3d).
  double soft_tissue = 0.0;
  // Tags bent round their limbs: each tag wrapped, without stretching, round a cylinder of this
  // radius (m) along its segment's long axis (LimbBend; flat where that axis is within 30° of the
  // tag's normal). 0 = flat tags. The radius must let every tag's quad with its white border
  // stay within a quarter turn of the axis. The scene's model, footage and truth carry the bent
  // corners (the tag centre stays on its tangent plane); the session's model keeps flat tags (its
  // [reconstruct] bent_tags says they are bent).
  double tag_bend_radius_m = 0.0;
  std::string motion = "walk";  // "walk" or "impact"
  WalkOptions walk;
  double impact_time_s = -1.0;  // impact motion: < 0 → at 60 % of the trial
  std::vector<Fault> faults;
  std::uint64_t seed = 1;  // rig variation, fault randomness (noise, drops, outliers)
  // Segment bodies (see bodies.h): drawn in the trial footage and hiding landmarks behind them
  // in the truth's visibility. false: tags float in space (nothing but tags occludes tags).
  bool render_bodies = true;
};

// A 2-D displacement of one tag in one camera frame (noise_px and outliers faults).
struct TagDisplacement {
  int camera = 0;
  int frame = 0;
  int tag = 0;  // index into Model::tags
  Eigen::Vector2d offset_px = Eigen::Vector2d::Zero();
  bool outlier = false;  // from the outliers fault (else jitter from noise_px)
};

// One term of a tag's soft-tissue offset (segment frame): gain × (q[coordinate] − reference).
struct SoftTissueTerm {
  int coordinate = 0;
  double reference = 0.0;  // radians: the coordinate at time 0
  Eigen::Vector3d gain_m_per_rad = Eigen::Vector3d::Zero();
};

// A tag's wobble after one impact (segment frame): zero before time_s, then
// amplitude · exp(−(t − time_s) / decay_s) · sin(2π · frequency_hz · (t − time_s)).
struct SoftTissueWobble {
  double time_s = 0.0;
  double frequency_hz = 15.0;
  double decay_s = 0.06;
  Eigen::Vector3d amplitude_m = Eigen::Vector3d::Zero();
};

// A foot strike: when and which foot (the leaf segment that struck the floor).
struct FootStrike {
  double time_s = 0.0;
  int segment = 0;  // index into Model::segments
};

struct Scene {
  skeleton::Model model;  // with tag landmark markers
  Motion motion;
  Rig true_rig;                    // the cameras as they really are (bias faults included)
  Rig claimed_rig;                 // the lab's calibration (calibration faults applied)
  double fps = 60.0;               // nominal rate of the truth
  int num_frames = 0;              // truth frames (at fps)
  std::vector<double> camera_fps;  // per camera (Hz); equal to fps unless SceneOptions::camera_fps
  // Per camera: frame f exposed at time_offset_s + f / (camera_fps · clock_rate) (s).
  std::vector<double> time_offset_s;
  // Per camera: its actual frame rate over camera_fps (the container's): fps_actual, drift_ppm.
  std::vector<double> clock_rate;
  // Per camera: its calibration recording's start (s) on camera 0's calibration clock
  // (calibration_start_offset_s relative to camera 0's): calibration frame f is exposed at
  // calibration_start_s + f / (calibration fps · clock_rate).
  std::vector<double> calibration_start_s;
  // Per camera: rolling-shutter line delay (s per row; 0 = global shutter). The capture time is
  // the exposure centre of the middle row; row r is exposed (r − (height − 1)/2)·delay later.
  std::vector<double> line_delay_s;
  // [camera][frame]: the camera frame actually shown (drops); its size is the camera's number
  // of trial frames, floor(seconds·camera_fps + 1e-9) — with start_offset_s S and clock_rate r
  // floor((seconds − S)·camera_fps·r + 1e-9): the recording stops with camera 0's.
  std::vector<std::vector<int>> source_frame;
  std::vector<TagDisplacement> displacements;  // sorted by camera, frame, tag
  std::vector<Fault> faults;
  std::uint64_t seed = 1;
  std::vector<SegmentBox> bodies;  // empty unless SceneOptions::render_bodies
  // Per tag (Model::tags order): its soft-tissue terms; empty without soft tissue.
  std::vector<std::vector<SoftTissueTerm>> soft_tissue;
  // With soft tissue: the foot strikes of the motion (time order) and, per tag, its wobbles
  // (one per strike of its leg; empty for a tag on no struck leg).
  std::vector<FootStrike> foot_strikes;
  std::vector<std::vector<SoftTissueWobble>> soft_tissue_wobble;
  // Per tag (Model::tags order): its bend in its own frame; empty when every tag is flat.
  std::vector<Bend> tag_bend;

  // The time of truth frame `frame` (nominal rate).
  double FrameTime(int frame) const { return frame / fps; }
  // The number of trial frames of camera `camera`.
  int CameraFrames(int camera) const { return static_cast<int>(source_frame.at(camera).size()); }
  // The time at which camera `camera` exposed the content of its frame `frame` (at the
  // camera's own rate).
  double CaptureTime(int camera, int frame) const;
};

// Builds the scene: rig from options.rig (its seed replaced by options.seed), the motion, and
// the faults' effects (claimed rig, time offsets, dropped frames, per-observation
// displacements, all deterministic for the seed). The model must carry tags; its tag landmark
// markers are added if missing. Throws kt::Error (kUsage) for a fault naming a camera the rig
// does not have, a motion the model cannot perform, seconds/fps ≤ 0, or camera_fps not empty
// and not one positive rate per camera (or giving a camera fewer than 2 frames).
Scene GenerateScene(const skeleton::Model& model, const SceneOptions& options);

// Tag `tag`'s soft-tissue offset from its bone-fixed place (metres, in its segment's frame) at
// coordinates `q` (Model::coordinates order) and time `t_s` (s, for the wobbles after foot
// strikes); zero without soft tissue.
Eigen::Vector3d SoftTissueOffset(const Scene& scene, int tag, const double* q, double t_s);

// The foot strikes of a motion over [0, seconds] (s). Feet: the leaf segments (without children,
// not the root) whose origin comes within 15 cm of the lowest any leaf's origin reaches (world +Y
// up). A strike: the foot's origin within 5 cm of its own lowest height, having descended faster
// than 0.3 m/s within the last 0.1 s, slows to under 0.05 m/s downward (sampled every
// millisecond); for the impact motion also `impact_time_s` (≥ 0) for each foot that is within
// 5 cm of its lowest at time 0. Sorted by time.
std::vector<FootStrike> FindFootStrikes(const skeleton::Model& model, const Motion& motion,
                                        double seconds, double impact_time_s = -1.0);

// One tag as camera `camera` sees it in frame `frame`.
struct TagView {
  int tag = 0;                    // index into Model::tags
  int id = 0;                     // tag id
  skeleton::RigidTransform pose;  // tag frame in the world at the capture time (displacement
                                  // faults applied: the tag is moved parallel to the image
                                  // plane so that its centre's image moves by the offset)
  double size_m = 0.0;
  bool front_facing = false;  // the tag's front faces the camera (angle < 85°)
  bool occluded = false;      // inside an occlusion fault window
  Bend bend;                  // Scene::tag_bend (flat without it)
};
// `time_shift_s` moves the instant within the exposure (motion-blur sub-exposures); the
// occlusion windows are tested at the shifted time as well.
std::vector<TagView> TagViews(const Scene& scene, int camera, int frame, double time_shift_s = 0.0);

// The faces of every segment body (Scene::bodies) as camera `camera` sees them in frame `frame`
// (segments posed at the capture time; displacement and occlusion faults do not apply).
std::vector<PlanarObject> BodyObjects(const Scene& scene, int camera, int frame,
                                      double time_shift_s = 0.0);

// Ground-truth image positions of every landmark in every camera frame (frame-major, then
// camera, then landmark; each camera has its own frames, Scene::CameraFrames; clean geometry:
// true rig, capture time — with a rolling shutter the time of the row the landmark's image lies
// on — no displacement faults; positions rounded to float32 as
// truth/landmarks.c3d stores them). `visible`: in front of the camera, inside the image, its tag
// front facing, not hidden by another tag's quad (with its white border) nearer to the camera, not
// hidden by a segment body (Scene::bodies; for a marker that is not a tag landmark, bodies of
// other segments only, since such a marker may sit inside its own segment's box), and not in
// an occlusion window.
struct Projection {
  int frame = 0;
  int camera = 0;
  int landmark = 0;         // index into Model::markers
  double u = 0.0, v = 0.0;  // pixels, OpenCV convention; NaN behind the camera
  bool visible = false;
};
std::vector<Projection> ComputeProjections(const Scene& scene);

// Writes the ground truth into `dir` (created if missing): calibration_true.toml,
// calibration_claimed.toml (metres), truth/landmarks.c3d (metres stated in the file),
// truth/derivatives.csv (t, then per landmark x y z vx vy vz ax ay az in m, m/s, m/s²),
// truth/coordinates.mot (degrees for rotations), truth/projections.csv
// (frame,camera,landmark,u,v,visible; the frame is the camera's own frame index),
// truth/faults.json (its "cameras" entries carry each camera's fps and frame count). Every
// file written atomically.
void WriteSceneTruth(const Scene& scene, const std::string& dir);

}  // namespace kt::synthetic
