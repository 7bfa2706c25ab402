// The built-in lower-body + trunk model with AprilTag-cluster markers, used by the synthetic
// scenes and the demo.
#pragma once

#include "kinetrace/skeleton/model.h"

namespace kt::skeleton {

struct BuiltinModelOptions {
  double height_m = 1.75;    // subject height; segment lengths scale with it
  double tag_size_m = 0.06;  // edge of the black square of every tag
  int first_tag_id = 0;      // tag ids are first_tag_id, first_tag_id + 1, … (tag36h11: < 587)
};

// Segments pelvis (free joint: 3 rotations + 3 translations), femur_r/l (ball hips),
// tibia_r/l (knee flexion), foot_r/l (ankle flexion + subtalar), torso (lumbar, 3 rotations);
// Y up, X forward (OpenSim's convention). Every segment carries tags (see TagAttachment),
// and the model's markers are the tag landmarks (Model::AddTagLandmarkMarkers).
Model BuiltinLowerBodyModel(const BuiltinModelOptions& options = {});

}  // namespace kt::skeleton
