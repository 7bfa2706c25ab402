// The shared state of the decision stage: option checks and the sizes of the inputs.
#include "diagnose_context.h"

#include "kinetrace/core/error.h"
#include "kinetrace/core/parallel.h"

namespace kt::reconstruct::internal {
namespace {

const DiagnoseOptions& Validated(const DiagnoseOptions& opt) {
  if (!(opt.false_alarm_rate > 0.0 && opt.false_alarm_rate < 1.0))
    throw Error::Usage("diagnose: false_alarm_rate must be in (0, 1)");
  if (opt.grid_cells < 1 || opt.grid_cells > 64)
    throw Error::Usage("diagnose: grid_cells must be in 1..64");
  if (!(opt.outlier_sigma > 1.0)) throw Error::Usage("diagnose: outlier_sigma must be > 1");
  if (opt.min_outlier_points < 1) throw Error::Usage("diagnose: min_outlier_points must be >= 1");
  if (opt.min_camera_observations < 0 || opt.min_noise_points < 0 || opt.min_landmark_samples < 0)
    throw Error::Usage("diagnose: the minimum observation counts must be >= 0");
  if (!(opt.outlier_floor_px >= 0.0) || !(opt.distance_floor_m >= 0.0) ||
      !(opt.distance_floor_px >= 0.0) || !(opt.explained_floor_px >= 0.0)) {
    throw Error::Usage(
        "diagnose: outlier_floor_px, distance_floor_m, distance_floor_px and explained_floor_px "
        "must be >= 0");
  }
  if (!(opt.camera_noise_ratio_floor >= 1.0))
    throw Error::Usage("diagnose: camera_noise_ratio_floor must be >= 1");
  if (opt.min_noise_cell_observations < 1)
    throw Error::Usage("diagnose: min_noise_cell_observations must be >= 1");
  return opt;
}

}  // namespace

DiagnoseContext::DiagnoseContext(const Rig& rig_, const MarkerTrajectories& landmarks,
                                 const DiagnoseOptions& options)
    : rig(rig_), lm(landmarks), opt(Validated(options)) {
  nc = static_cast<int>(rig.size());
  nl = static_cast<int>(lm.num_markers());
  nf = static_cast<int>(lm.num_frames());
  fps = lm.time_base().rate_hz();
  if (nc < 2) throw Error::Usage("diagnose: the rig needs at least 2 cameras");
  if (!(fps > 0.0)) throw Error::BadInput("landmarks", "no frame rate");
  threads = ResolveThreads(opt.threads);
}

}  // namespace kt::reconstruct::internal
