#include "kinetrace/pipeline/artefacts.h"

#include <filesystem>

namespace kt::pipeline {

namespace {

constexpr const char* kFileNames[kNumArtefacts] = {"calibration.toml",
                                                   "calibration_report.json",
                                                   "landmarks_raw.c3d",
                                                   "residuals.csv",
                                                   "reconstruct.json",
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

}  // namespace kt::pipeline
