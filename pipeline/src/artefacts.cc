#include "kinetrace/pipeline/artefacts.h"

#include <filesystem>

#include "kinetrace/core/error.h"

namespace kt::pipeline {

namespace {

constexpr const char* kFileNames[kNumArtefacts] = {"calibration.toml",
                                                   "calibration_report.json",
                                                   "calibration_sync.json",
                                                   "landmarks_raw.c3d",
                                                   "residuals.csv",
                                                   "reconstruct.json",
                                                   "sync.json",
                                                   "diagnosis.json",
                                                   "diagnosis_after_fix.json",
                                                   "landmarks_fixed.c3d",
                                                   "residuals_fixed.csv",
                                                   "calibration_fixed.toml",
                                                   "landmarks_smoothed.c3d",
                                                   "landmarks_smoothed.trc",
                                                   "derivatives.csv",
                                                   "smoothing.json",
                                                   "coordinates.mot",
                                                   "marker_errors.sto",
                                                   "fit.json",
                                                   "report.html",
                                                   "run.json"};

}  // namespace

ArtefactLayout::ArtefactLayout(std::string dir) : dir_(std::move(dir)) {}

const char* ArtefactLayout::FileName(Artefact artefact) {
  return kFileNames[static_cast<int>(artefact)];
}

std::string ArtefactLayout::Path(Artefact artefact) const {
  const auto& staged = staged_[static_cast<std::size_t>(artefact)];
  return staged ? *staged : FinalPath(artefact);
}

std::string ArtefactLayout::FinalPath(Artefact artefact) const {
  const auto& own = paths_[static_cast<std::size_t>(artefact)];
  if (own) return *own;
  return (std::filesystem::path(dir_) / FileName(artefact)).string();
}

bool ArtefactLayout::Exists(Artefact artefact) const {
  const std::string p = Path(artefact);
  return !p.empty() && std::filesystem::exists(p);
}

void ArtefactLayout::Set(Artefact artefact, std::string path) {
  paths_[static_cast<std::size_t>(artefact)] = std::move(path);
}

void ArtefactLayout::StageAt(Artefact artefact, std::string path) {
  if (Wanted(artefact)) staged_[static_cast<std::size_t>(artefact)] = std::move(path);
}

void CommitStaged(ArtefactLayout& layout) {
  for (int a = 0; a < kNumArtefacts; ++a) {
    auto& staged = layout.staged_[static_cast<std::size_t>(a)];
    if (!staged) continue;
    const std::string to = layout.FinalPath(static_cast<Artefact>(a));
    std::error_code ec;
    if (std::filesystem::exists(*staged, ec)) {
      std::filesystem::rename(*staged, to, ec);
      if (ec) throw Error::Io(to, "cannot move the artefact into place: " + ec.message());
    }
    staged.reset();
  }
}

std::vector<NamedPath> ArtefactPaths(const ArtefactLayout& layout) {
  std::vector<NamedPath> paths;
  for (int a = 0; a < kNumArtefacts; ++a) {
    const auto artefact = static_cast<Artefact>(a);
    if (layout.Wanted(artefact)) {
      paths.push_back({ArtefactLayout::FileName(artefact), layout.Path(artefact)});
    }
  }
  return paths;
}

std::vector<NamedPath> SessionInputFiles(const Session& session) {
  std::vector<NamedPath> files = {{"the session file", session.path},
                                  {"the session's calibration file", session.calibration_file},
                                  {"the session's board file", session.board_file},
                                  {"the session's model file", session.model_file}};
  for (const SessionCamera& c : session.cameras) {
    files.push_back({c.name + " trial footage", c.trial});
    files.push_back({c.name + " calibration footage", c.calibration});
    files.push_back({c.name + " timestamps", c.timestamps});
  }
  return files;
}

}  // namespace kt::pipeline
