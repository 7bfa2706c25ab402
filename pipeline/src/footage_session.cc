#include "kinetrace/pipeline/footage_session.h"

#include "kinetrace/core/error.h"
#include "kinetrace/vision/footage.h"

namespace kt::pipeline {

Session SessionFromFootage(const Rig& rig, const std::string& calibration_file,
                           const std::vector<std::string>& footage, const std::string& marker_map,
                           double fps) {
  if (footage.size() != rig.size()) {
    throw Error::Usage("reconstruct: --footage lists " + std::to_string(footage.size()) +
                       " cameras but '" + calibration_file + "' has " + std::to_string(rig.size()));
  }
  Session s = ReadMarkerMapToml(marker_map);
  s.path.clear();
  s.fps = fps;
  if (!(s.fps > 0.0)) {
    const vision::FrameReader first(footage[0]);
    s.fps = first.fps();
    if (!(s.fps > 0.0)) {
      throw Error::Usage("reconstruct: '" + footage[0] +
                         "' has no frame rate (an image folder): give --fps");
    }
  }
  for (std::size_t i = 0; i < rig.size(); ++i) {
    SessionCamera cam;
    cam.name = rig.camera(i).name();
    cam.trial = footage[i];
    s.cameras.push_back(cam);
  }
  return s;
}

}  // namespace kt::pipeline
