// A small synthetic lab for tests that render footage: a few 640×480 cameras round a
// 1.5 m × 1.5 m volume, the subject walking through its centre, trial footage only.
#pragma once

#include <cstdint>

#include "kinetrace/synthetic/session_writer.h"

namespace kt::testing {

// `cameras` cameras, `seconds` of trial at the default 60 fps, the subject walking at
// `walk_speed_m_s` through the volume's centre (0: in place), no calibration footage, 2 threads.
inline synthetic::SynthOptions SmallLabOptions(int cameras, double seconds, std::uint64_t seed,
                                               double walk_speed_m_s = 0.0) {
  synthetic::SynthOptions o;
  o.scene.rig.cameras = cameras;
  o.scene.rig.width = 640;
  o.scene.rig.height = 480;
  o.scene.rig.volume_x_m = 1.5;
  o.scene.rig.volume_z_m = 1.5;
  o.scene.seconds = seconds;
  o.scene.seed = seed;
  o.scene.walk.speed_m_s = walk_speed_m_s;
  o.scene.walk.start_x_m = -0.5 * walk_speed_m_s * seconds;
  o.render_calibration = false;
  o.threads = 2;
  return o;
}

}  // namespace kt::testing
