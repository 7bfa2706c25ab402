// Checks of a session's marker map made before any stage runs, so that a mistake in the
// session file stops the run at once instead of silently dropping a tag.
#pragma once

#include "kinetrace/core/session.h"
#include "kinetrace/skeleton/model.h"

namespace kt::pipeline {

// Throws kt::Error (kBadInput, naming the session file) for an unknown tag family or a tag id
// outside the family's code words (0 … codes − 1).
void CheckMarkerMap(const Session& session);

// Throws kt::Error (kBadInput, naming the session file) for a tag whose segment is not one of
// the model's, or none of whose landmarks (TagLandmarkNames) is a marker of the model: the fit
// would ignore it.
void CheckModelCoversTags(const Session& session, const skeleton::Model& model);

}  // namespace kt::pipeline
