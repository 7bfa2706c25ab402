// What a run records of each stage in run.json, so that a later run reuses a stage's artefacts
// only when nothing the stage depends on has changed (not installed).
//
// A stage's record (run.json `stages.<name>`) holds, besides seconds and summary:
//   version    the kinetrace version that ran it
//   settings   the canonical text of every session setting and input file the stage depends on
//              (StageSettings)
//   artefacts  {file name: content digest} of the artefacts it wrote (FileDigest)
// A stage is reusable (CheckReusable) when its record exists and all three still match.
#pragma once

#include <string>
#include <vector>

#include "kinetrace/core/json.h"
#include "kinetrace/core/session.h"
#include "kinetrace/pipeline/artefacts.h"
#include "kinetrace/pipeline/run.h"

namespace kt::pipeline {

// The artefacts a stage may write, in layout order.
std::vector<Artefact> StageArtefacts(Stage stage);

// The canonical text of what `stage` depends on in the session: the session tables it reads and,
// for each input file, its path, size and modification time (footage is identified, not hashed).
// Equal text ⇔ the stage would be given the same input.
std::string StageSettings(Stage stage, const Session& session);

// A 64-bit FNV-1a digest of the file's bytes as 16 hex digits. Throws kt::Error (kIo) when
// the file cannot be read.
std::string FileDigest(const std::string& path);

// The record of a stage that just completed: version, settings and the digests of the stage's
// artefacts that exist.
nlohmann::json StageManifest(Stage stage, const Session& session, const ArtefactLayout& layout);

// Throws kt::Error (kBadInput, naming run.json) when the recorded stage `stage` cannot be
// reused: no record (the stage has not completed in this folder), another version, other
// settings or inputs, or an artefact missing or changed since. The message names the stage to
// run from.
void CheckReusable(Stage stage, const nlohmann::json& state, const Session& session,
                   const ArtefactLayout& layout);

// Removes the artefacts of `stage` that exist. Throws kt::Error (kIo) when one cannot be
// removed.
void RemoveStageArtefacts(Stage stage, const ArtefactLayout& layout);

// An exclusive advisory lock (flock) on `<dir>/.kinetrace.lock`, held while the object lives.
// Throws kt::Error (kUsage) when another process holds it, naming the folder; (kIo) when the
// lock file cannot be created.
class OutputFolderLock {
 public:
  explicit OutputFolderLock(const std::string& dir);
  ~OutputFolderLock();
  OutputFolderLock(const OutputFolderLock&) = delete;
  OutputFolderLock& operator=(const OutputFolderLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace kt::pipeline
