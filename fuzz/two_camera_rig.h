// The fixed rig of the fuzz targets that read per-camera tables: two 640×480 pinhole cameras
// named cam_0 and cam_1.
#pragma once

#include "kinetrace/core/camera.h"
#include "kinetrace/core/rig.h"

inline const kt::Rig& TwoCameraRig() {
  static const kt::Rig rig = [] {
    kt::Rig r;
    for (const char* name : {"cam_0", "cam_1"}) {
      r.Add(kt::Camera(name, 640, 480, 500.0, 500.0, 320.0, 240.0, 0.0,
                       kt::DistortionModel::kRadialTangential, {0.0, 0.0, 0.0, 0.0, 0.0}));
    }
    return r;
  }();
  return rig;
}
