// Image velocities along each (landmark, camera) track (see diagnose_context.h).
#include <algorithm>
#include <tuple>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {

bool SameTrack(const std::vector<Obs>& obs, int a, int b) {
  return obs[a].landmark == obs[b].landmark && obs[a].camera == obs[b].camera;
}

void ComputeImageVelocities(DiagnoseContext* ctx) {
  std::vector<Obs>& obs = ctx->obs;
  const double fps = ctx->fps;
  const long no = static_cast<long>(obs.size());
  std::vector<int>& track = ctx->track;
  track.resize(no);
  for (long i = 0; i < no; ++i) track[i] = static_cast<int>(i);
  std::sort(track.begin(), track.end(), [&](int a, int b) {
    return std::tie(obs[a].landmark, obs[a].camera, obs[a].frame) <
           std::tie(obs[b].landmark, obs[b].camera, obs[b].frame);
  });
  for (long k = 0; k < no; ++k) {
    const int i = track[k];
    const int prev =
        k > 0 && SameTrack(obs, track[k - 1], i) && obs[track[k - 1]].frame == obs[i].frame - 1
            ? track[k - 1]
            : -1;
    const int next =
        k + 1 < no && SameTrack(obs, track[k + 1], i) && obs[track[k + 1]].frame == obs[i].frame + 1
            ? track[k + 1]
            : -1;
    if (prev >= 0 && next >= 0) {
      obs[i].velocity = (obs[next].pixel - obs[prev].pixel) * (0.5 * fps);
    } else if (next >= 0) {
      obs[i].velocity = (obs[next].pixel - obs[i].pixel) * fps;
    } else if (prev >= 0) {
      obs[i].velocity = (obs[i].pixel - obs[prev].pixel) * fps;
    }
  }
}

}  // namespace kt::reconstruct::internal
