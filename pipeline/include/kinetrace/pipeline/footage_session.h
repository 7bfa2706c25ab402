// A session assembled from files given one by one (`kinetrace reconstruct --footage`): the
// cameras of a calibration, one trial footage per camera and a marker map.
#pragma once

#include <string>
#include <vector>

#include "kinetrace/core/rig.h"
#include "kinetrace/core/session.h"

namespace kt::pipeline {

// The session of `rig`'s cameras (names in rig order) filming footage[i] (a video or image
// folder, same order), with the tags of the marker map TOML `marker_map` ([markers] as in a
// session file) at `fps` frames per second (≤ 0: the first video's rate). The session has no
// path (relative paths stay as given). Throws kt::Error: kUsage when the footage count differs
// from the rig's cameras or the rate is unknown (an image folder without fps); the marker
// map reader's and frame reader's errors.
Session SessionFromFootage(const Rig& rig, const std::string& calibration_file,
                           const std::vector<std::string>& footage, const std::string& marker_map,
                           double fps);

}  // namespace kt::pipeline
