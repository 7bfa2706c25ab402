// A synthetic scene's cameras as the sync sees them, without rendering: every visible tag
// landmark's exact projection (plus optional Gaussian noise) as sync points, and each camera's
// true timing — for tests and benchmarks of reconstruct::EstimateSync.
#pragma once

#include <cstdint>
#include <vector>

#include "kinetrace/reconstruct/sync.h"
#include "kinetrace/synthetic/scene.h"

namespace kt::synthetic {

// Per camera (rig order), per own frame: the visible tag landmarks' projections
// (ComputeProjections) with keys as reconstruct::SyncPointsOfTags gives them (tag id·5 for the
// centre, + 1 … 4 for corners 0 … 3), each coordinate plus N(0, noise_px²) drawn from `seed`.
std::vector<reconstruct::SyncFrames> ProjectedSyncPoints(const Scene& scene, double noise_px,
                                                         std::uint64_t seed);

// Camera `camera`'s true timing in the sync's model (reconstruct/sync.h): its frame 0's
// exposure time on camera 0's clock minus camera 0's (s) and its frame rate over the scene's
// nominal fps, both relative to camera 0 (the reference).
struct TrueTiming {
  double frame0_s = 0.0;
  double rate_ratio = 1.0;
};
TrueTiming TrueCameraTiming(const Scene& scene, int camera);

}  // namespace kt::synthetic
