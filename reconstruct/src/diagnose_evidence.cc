// Whether there is enough to test: the cameras, landmarks and noise estimate that rest on too
// few observations are insufficient (see diagnose_context.h).
#include <algorithm>
#include <string>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {
namespace {

std::string Count(long n, const char* what, int needed) {
  return std::to_string(n) + " " + what + " (needs ≥ " + std::to_string(needed) + ")";
}

}  // namespace

void CheckEvidence(const DiagnoseContext& ctx, Diagnosis* d) {
  const DiagnoseOptions& opt = ctx.opt;
  std::vector<long> in_table(ctx.nc, 0), in_joint(ctx.nc, 0);
  for (const Obs& o : ctx.obs) ++in_table[o.camera];
  if (ctx.joint.ok) {
    for (const JointObservation& jo : ctx.joint_in.observations) ++in_joint[jo.camera];
  }
  for (int c = 0; c < ctx.nc; ++c) {
    CameraDiagnosis& cd = d->cameras[c];
    cd.joint_observations = in_joint[c];
    if (std::find(opt.dropped_cameras.begin(), opt.dropped_cameras.end(), c) !=
        opt.dropped_cameras.end()) {
      if (!cd.systematic) cd.reasons.insert(cd.reasons.begin(), "dropped: not tested");
      continue;
    }
    if (cd.systematic || in_joint[c] >= opt.min_camera_observations) continue;
    cd.insufficient = true;
    std::string why;
    if (in_table[c] < opt.min_camera_observations) {
      why = Count(in_table[c], "observations", opt.min_camera_observations);
    } else if (!ctx.joint.ok) {
      why = "no joint estimate of the camera corrections (" + std::to_string(in_table[c]) +
            " observations in the table)";
    } else {
      why = Count(in_joint[c], "observations", opt.min_camera_observations) +
            " in the joint estimate, of " + std::to_string(in_table[c]) + " in the table";
    }
    cd.reasons.insert(cd.reasons.begin(), why);
  }
  for (LandmarkDiagnosis& ld : d->landmarks) {
    if (ld.systematic || ld.samples >= opt.min_landmark_samples) continue;
    ld.insufficient = true;
    ld.reasons.insert(ld.reasons.begin(),
                      Count(ld.samples, "residual components", opt.min_landmark_samples));
  }
  d->noise_points = 0;
  for (const Point& p : ctx.points) {
    int n = 0;
    for (int i = p.begin; i < p.end; ++i) n += ctx.obs[i].used;
    d->noise_points += n >= 2;
  }
}

}  // namespace kt::reconstruct::internal
