#include "run_manifest.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "kinetrace/core/error.h"

namespace kt::pipeline {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// "path size mtime" of an input file, "path missing" when it does not exist, "" for no path.
std::string Identity(const std::string& path) {
  if (path.empty()) return "-";
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  if (ec) return path + " missing";
  const auto mtime = fs::last_write_time(path, ec).time_since_epoch().count();
  return path + " " + std::to_string(size) + " " + std::to_string(ec ? 0 : mtime);
}

// Doubles written exactly (hex float) so that equal text means equal values.
std::string Exact(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%a", v);
  return buf;
}

void MarkerSettings(const Session& s, std::ostringstream& os) {
  os << "markers " << s.tag_family << " " << Exact(s.tag_size_m) << " " << s.landmarks << "\n";
  for (const SessionTag& t : s.tags) os << "tag " << t.id << " " << t.segment << "\n";
}

// record[key] when it is a string, else "".
std::string Text(const json& record, const char* key) {
  const auto it = record.find(key);
  return it != record.end() && it->is_string() ? it->get<std::string>() : std::string();
}

}  // namespace

std::vector<Artefact> StageArtefacts(Stage stage) {
  switch (stage) {
    case Stage::kCalibrate:
      return {Artefact::kCalibration, Artefact::kCalibrationReport, Artefact::kCalibrationSync};
    case Stage::kReconstruct:
      return {Artefact::kLandmarksRaw, Artefact::kResiduals, Artefact::kReconstructReport,
              Artefact::kSyncReport};
    case Stage::kDiagnose:
      return {Artefact::kDiagnosis, Artefact::kDiagnosisAfterFix, Artefact::kLandmarksFixed,
              Artefact::kResidualsFixed, Artefact::kCalibrationFixed};
    case Stage::kSmooth:
      return {Artefact::kLandmarksSmoothed, Artefact::kLandmarksSmoothedTrc, Artefact::kDerivatives,
              Artefact::kSmoothingReport};
    case Stage::kFit:
      return {Artefact::kCoordinates, Artefact::kMarkerErrors, Artefact::kFitReport};
    case Stage::kReport:
      return {Artefact::kReport};
  }
  return {};
}

std::string StageSettings(Stage stage, const Session& s) {
  std::ostringstream os;
  switch (stage) {
    case Stage::kCalibrate:
      // Both sources (the lab's file, the board footage), whichever was used: resuming needs
      // neither --recalibrate again nor the same choice.
      os << "file " << Identity(s.calibration_file) << "\nboard " << Identity(s.board_file)
         << "\nworld_frame " << s.world_frame << "\nframe_step " << s.calibration_frame_step
         << "\n";
      for (const SessionCamera& c : s.cameras) {
        os << "camera " << c.name << " " << Identity(c.calibration);
        if (c.calibration_frame_offset != 0 || c.calibration_time_offset_s != 0.0 ||
            c.rate_ratio != 1.0) {
          os << " timing " << c.calibration_frame_offset << " "
             << Exact(c.calibration_time_offset_s) << " " << Exact(c.rate_ratio);
        }
        os << "\n";
      }
      if (s.sync_auto) os << "sync auto " << Exact(s.sync_max_offset_s) << "\n";
      break;
    case Stage::kReconstruct:
      os << "fps " << Exact(s.fps) << "\ntrack_tags " << s.reconstruct_track_tags << "\nbent_tags "
         << s.reconstruct_bent_tags << "\n";
      for (const SessionCamera& c : s.cameras) {
        os << "camera " << c.name << " " << Identity(c.trial) << " " << c.frame_offset << " "
           << Exact(c.time_offset_s) << " " << Identity(c.timestamps);
        if (c.rate_ratio != 1.0) os << " rate " << Exact(c.rate_ratio);
        os << "\n";
      }
      if (s.sync_auto) os << "sync auto " << Exact(s.sync_max_offset_s) << "\n";
      MarkerSettings(s, os);
      break;
    case Stage::kDiagnose:
      os << "fix " << s.diagnose_fix << "\n";
      MarkerSettings(s, os);
      break;
    case Stage::kSmooth:
      os << "method " << s.smoothing_method << "\nm " << s.smoothing_m << "\nmode "
         << s.smoothing_mode << "\nvalue "
         << (s.smoothing_value ? Exact(*s.smoothing_value) : std::string("-")) << "\njoint "
         << s.smoothing_joint << "\nmax_gap_s " << Exact(s.smoothing_max_gap_s)
         << "\nmin_bridge_run " << s.smoothing_min_bridge_run << "\ncontinue_on_systematic "
         << s.continue_on_systematic << "\n";
      break;
    case Stage::kFit:
      os << "model " << s.model_builtin << " " << Identity(s.model_file) << " "
         << Exact(s.model_height_m) << "\n";
      MarkerSettings(s, os);
      break;
    case Stage::kReport:
      break;
  }
  return os.str();
}

std::string FileDigest(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error::Io(path, "cannot read the file to fingerprint it");
  std::uint64_t h = 14695981039346656037ull;
  char buf[1 << 16];
  while (in) {
    in.read(buf, sizeof buf);
    for (std::streamsize i = 0; i < in.gcount(); ++i) {
      h ^= static_cast<unsigned char>(buf[i]);
      h *= 1099511628211ull;
    }
  }
  if (in.bad()) throw Error::Io(path, "read error while fingerprinting the file");
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h));
  return hex;
}

json StageManifest(Stage stage, const Session& session, const ArtefactLayout& layout) {
  json artefacts = json::object();
  for (Artefact a : StageArtefacts(stage)) {
    if (layout.Exists(a)) artefacts[ArtefactLayout::FileName(a)] = FileDigest(layout.Path(a));
  }
  return {{"version", KT_VERSION},
          {"settings", StageSettings(stage, session)},
          {"artefacts", artefacts}};
}

void CheckReusable(Stage stage, const json& state, const Session& session,
                   const ArtefactLayout& layout) {
  const std::string run_json = layout.Path(Artefact::kRunState);
  const std::string name = StageName(stage);
  auto refuse = [&](const std::string& why) {
    throw Error::BadInput(run_json, "cannot reuse the " + name + " stage: " + why + "; run from " +
                                        name + " (--from " + name + ")");
  };
  const auto stages = state.find("stages");
  if (stages == state.end() || !stages->is_object() || !stages->contains(name)) {
    refuse("it has not completed in this folder");
  }
  const json& record = (*stages)[name];
  if (!record.is_object() || !record.contains("artefacts") || !record["artefacts"].is_object()) {
    refuse("its record has no artefact fingerprints (written by an older kinetrace)");
  }
  if (Text(record, "version") != KT_VERSION) {
    refuse("it was run by kinetrace " + Text(record, "version") + ", this is " + KT_VERSION);
  }
  if (Text(record, "settings") != StageSettings(stage, session)) {
    refuse("the session's settings or input files it depends on changed since");
  }
  for (Artefact a : StageArtefacts(stage)) {
    const char* file = ArtefactLayout::FileName(a);
    const bool recorded = record["artefacts"].contains(file);
    if (recorded != layout.Exists(a)) {
      refuse(std::string(file) + (recorded ? " is missing" : " was not written by it"));
    }
    if (recorded && (!record["artefacts"][file].is_string() ||
                     record["artefacts"][file].get<std::string>() != FileDigest(layout.Path(a)))) {
      refuse(std::string(file) + " changed since");
    }
  }
}

void RemoveStageArtefacts(Stage stage, const ArtefactLayout& layout) {
  for (Artefact a : StageArtefacts(stage)) {
    const std::string path = layout.Path(a);
    std::error_code ec;
    if (!path.empty() && fs::remove(path, ec) == false && ec) {
      throw Error::Io(path, "cannot remove the stale artefact: " + ec.message());
    }
  }
}

OutputFolderLock::OutputFolderLock(const std::string& dir) {
  const std::string path = (fs::path(dir) / ".kinetrace.lock").string();
  fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0)
    throw Error::Io(path, std::string("cannot create the lock file: ") + strerror(errno));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    ::close(fd_);
    fd_ = -1;
    if (err == EWOULDBLOCK) {
      throw Error::Usage("another kinetrace run is using the output folder '" + dir +
                         "'; wait for it or choose another --out");
    }
    throw Error::Io(path, std::string("cannot lock the output folder: ") + strerror(err));
  }
}

OutputFolderLock::~OutputFolderLock() {
  if (fd_ >= 0) ::close(fd_);
}

}  // namespace kt::pipeline
