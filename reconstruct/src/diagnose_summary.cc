// The overall verdict: distinct kinds and findings in words (see diagnose_context.h).
#include <algorithm>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {

void Summarize(const DiagnoseContext& ctx, Diagnosis* d) {
  auto add_kind = [&](ErrorKind k) {
    if (std::find(d->kinds.begin(), d->kinds.end(), k) == d->kinds.end()) d->kinds.push_back(k);
  };
  for (const CameraDiagnosis& cd : d->cameras) {
    if (!cd.systematic) continue;
    add_kind(cd.kind);
    d->findings.push_back(cd.name + ": " + cd.reasons.front());
  }
  long sys_landmarks = 0, sys_distances = 0, sys_windows = 0;
  for (const LandmarkDiagnosis& ld : d->landmarks) {
    if (!ld.systematic) continue;
    ++sys_landmarks;
    // An unexplained landmark is the systematic camera's symptom where there is one.
    if (ld.kind != ErrorKind::kUnexplained || ctx.camera_cause == ErrorKind::kNone)
      add_kind(ld.kind);
  }
  for (const DistanceDiagnosis& dd : d->distances) {
    if (dd.systematic) {
      ++sys_distances;
      add_kind(dd.kind);
    }
  }
  for (const WindowDiagnosis& wd : d->windows) {
    if (wd.systematic) {
      ++sys_windows;
      add_kind(wd.kind);
    }
  }
  if (sys_landmarks > 0)
    d->findings.push_back(std::to_string(sys_landmarks) + " landmark(s) with systematic residuals");
  if (sys_distances > 0)
    d->findings.push_back(std::to_string(sys_distances) +
                          " rigid distance(s) off or position dependent");
  if (sys_windows > 0)
    d->findings.push_back(std::to_string(sys_windows) + " time window(s) with transient errors");
  d->systematic = !d->kinds.empty();
  // What could not be tested: listed beside evidence of an error, the verdict without it.
  bool untested = false;
  for (const CameraDiagnosis& cd : d->cameras) {
    if (!cd.insufficient) continue;
    untested = true;
    d->findings.push_back(cd.name + ": " + cd.reasons.front());
  }
  if (ctx.opt.noise_px <= 0.0 && d->noise_points < ctx.opt.min_noise_points) {
    untested = true;
    d->findings.push_back("noise estimate: " + std::to_string(d->noise_points) +
                          " points seen by ≥ 2 cameras (needs ≥ " +
                          std::to_string(ctx.opt.min_noise_points) + ")");
  }
  d->insufficient = !d->systematic && untested;
  if (d->insufficient) {
    d->findings.insert(d->findings.begin(),
                       "insufficient: too few observations to tell systematic from random error");
  } else if (!d->systematic) {
    d->findings.push_back(
        Fmt("random: residuals consistent with detector noise σ = %.3f px", ctx.sigma));
  }
}

}  // namespace kt::reconstruct::internal
