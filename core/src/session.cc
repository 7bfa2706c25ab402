#include "kinetrace/core/session.h"

#include <cmath>
#include <filesystem>
#include <set>
#include <sstream>
#include <string>

#include "io/calibration_toml_internal.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/toml_text.h"
#include "kinetrace/core/units.h"

namespace kt {
namespace {

namespace fs = std::filesystem;

class Reader {
 public:
  Reader(const std::string& file, const fs::path& folder) : file_(file), folder_(folder) {}

  [[noreturn]] void Fail(const toml::node* node, const std::string& msg) const {
    throw internal::TomlNodeError(file_, node, msg);
  }

  // Checks that `table` has only the given keys.
  void OnlyKeys(const toml::table& table, const std::string& where,
                std::initializer_list<std::string_view> keys) const {
    for (const auto& [k, node] : table) {
      bool ok = false;
      for (std::string_view key : keys) ok = ok || k.str() == key;
      if (!ok) Fail(&node, "unknown key '" + std::string(k.str()) + "' in " + where);
    }
  }

  std::string String(const toml::node& n, const std::string& what) const {
    const auto v = n.value<std::string>();
    if (!v || !n.is_string()) Fail(&n, what + " must be a string");
    return *v;
  }
  double Number(const toml::node& n, const std::string& what) const {
    const auto v = n.value<double>();
    if (!v || !(n.is_number()) || !std::isfinite(*v)) Fail(&n, what + " must be a finite number");
    return *v;
  }
  int Integer(const toml::node& n, const std::string& what) const {
    if (!n.is_integer()) Fail(&n, what + " must be an integer");
    const std::int64_t v = *n.value<std::int64_t>();
    if (v < -1000000 || v > 1000000) Fail(&n, what + " is out of range");
    return static_cast<int>(v);
  }
  bool Bool(const toml::node& n, const std::string& what) const {
    if (!n.is_boolean()) Fail(&n, what + " must be true or false");
    return *n.value<bool>();
  }
  std::string Path(const toml::node& n, const std::string& what) const {
    const std::string s = String(n, what);
    if (s.empty()) return s;
    const fs::path p(s);
    return (p.is_absolute() ? p : folder_ / p).lexically_normal().string();
  }

 private:
  std::string file_;
  fs::path folder_;
};

// The [markers] table (`mn`), lengths in `unit` metres.
void ParseMarkers(const Reader& r, const toml::node& mn, double unit, Session* s) {
  const toml::table* m = mn.as_table();
  if (m == nullptr) r.Fail(&mn, "markers must be a table");
  r.OnlyKeys(*m, "[markers]", {"family", "tag_size", "landmarks", "tags"});
  if (const auto* n = m->get("family")) s->tag_family = r.String(*n, "markers.family");
  if (const auto* n = m->get("tag_size")) {
    s->tag_size_m = r.Number(*n, "markers.tag_size") * unit;
    if (!(s->tag_size_m > 0.0)) r.Fail(n, "markers.tag_size must be positive");
  }
  if (const auto* n = m->get("landmarks")) {
    s->landmarks = r.String(*n, "markers.landmarks");
    if (s->landmarks != "centre" && s->landmarks != "corners" && s->landmarks != "centre+corners") {
      r.Fail(n, "markers.landmarks must be centre, corners or centre+corners");
    }
  }
  if (const auto* n = m->get("tags")) {
    const toml::array* tags = n->as_array();
    if (tags == nullptr) r.Fail(n, "markers.tags must be an array of {id, segment}");
    std::set<int> ids;
    for (const toml::node& tn : *tags) {
      const toml::table* t = tn.as_table();
      if (t == nullptr) r.Fail(&tn, "markers.tags entries must be {id = …, segment = …}");
      r.OnlyKeys(*t, "a markers.tags entry", {"id", "segment"});
      SessionTag tag;
      const auto* id = t->get("id");
      const auto* seg = t->get("segment");
      if (id == nullptr || seg == nullptr) r.Fail(&tn, "a tag needs id and segment");
      tag.id = r.Integer(*id, "tag id");
      if (tag.id < 0 || !ids.insert(tag.id).second) r.Fail(id, "tag ids must be ≥ 0 and unique");
      tag.segment = r.String(*seg, "tag segment");
      s->tags.push_back(tag);
    }
    if (!s->tags.empty() && !(s->tag_size_m > 0.0)) r.Fail(n, "markers.tag_size is required");
  }
}

// The [session] table of `root` into *out (name, fps); returns the length unit in metres.
double ParseSessionTable(const Reader& r, const toml::table& root, const std::string& path,
                         Session* out) {
  Session& s = *out;
  double unit = 1.0;
  const toml::table* sess = root["session"].as_table();
  if (sess == nullptr) throw Error::BadInput(path, "session file: no [session] table");
  r.OnlyKeys(*sess, "[session]", {"name", "fps", "length_unit"});
  if (const auto* n = sess->get("name")) s.name = r.String(*n, "session.name");
  if (const auto* n = sess->get("length_unit")) {
    LengthUnit lu;
    if (!ParseLengthUnit(r.String(*n, "session.length_unit"), &lu)) {
      r.Fail(n, "unknown length unit (m, cm or mm)");
    }
    unit = MetresPer(lu);
  }
  const auto* fps = sess->get("fps");
  if (fps == nullptr) throw Error::BadInput(path, "session file: [session] needs fps");
  s.fps = r.Number(*fps, "session.fps");
  if (!(s.fps >= 0.001 && s.fps <= 100000.0)) {
    r.Fail(fps, "session.fps must be between 0.001 and 100000 Hz");
  }
  return unit;
}

// The [calibration] table (`*cn`) into *out.
void ParseCalibration(const Reader& r, const toml::node* cn, Session* out) {
  Session& s = *out;
  const toml::table* c = cn->as_table();
  if (c == nullptr) r.Fail(cn, "calibration must be a table");
  r.OnlyKeys(*c, "[calibration]", {"file", "board", "world_frame", "frame_step"});
  if (const auto* n = c->get("file")) s.calibration_file = r.Path(*n, "calibration.file");
  if (const auto* n = c->get("board")) s.board_file = r.Path(*n, "calibration.board");
  if (const auto* n = c->get("world_frame")) {
    s.world_frame = r.String(*n, "calibration.world_frame");
    const bool ok = s.world_frame.rfind("board:", 0) == 0 || s.world_frame.rfind("camera:", 0) == 0;
    if (!ok) r.Fail(n, "world_frame must be board:<frame> or camera:<index>");
  }
  if (const auto* n = c->get("frame_step")) {
    s.calibration_frame_step = r.Integer(*n, "calibration.frame_step");
    if (s.calibration_frame_step < 1) r.Fail(n, "calibration.frame_step must be ≥ 1");
  }
}

// The [[camera]] tables of `root` into out->cameras (at least one required).
void ParseCameras(const Reader& r, const toml::table& root, const std::string& path, Session* out) {
  Session& s = *out;
  const toml::node* cams = root.get("camera");
  const toml::array* arr = cams != nullptr ? cams->as_array() : nullptr;
  if (arr == nullptr || arr->empty()) {
    throw Error::BadInput(path, "session file: no [[camera]] tables");
  }
  std::set<std::string> names;
  for (const toml::node& node : *arr) {
    const toml::table* t = node.as_table();
    if (t == nullptr) r.Fail(&node, "[[camera]] entries must be tables");
    r.OnlyKeys(*t, "[[camera]]",
               {"name", "trial", "calibration", "frame_offset", "time_offset_ms", "rate_ratio",
                "timestamps", "calibration_frame_offset", "calibration_time_offset_ms"});
    SessionCamera c;
    const auto* n = t->get("name");
    if (n == nullptr) r.Fail(&node, "a [[camera]] needs a name");
    c.name = r.String(*n, "camera.name");
    if (c.name.empty() || !names.insert(c.name).second) {
      r.Fail(n, "camera names must be non-empty and unique ('" + c.name + "')");
    }
    if (const auto* v = t->get("trial")) c.trial = r.Path(*v, "camera.trial");
    if (const auto* v = t->get("calibration")) c.calibration = r.Path(*v, "camera.calibration");
    if (const auto* v = t->get("frame_offset"))
      c.frame_offset = r.Integer(*v, "camera.frame_offset");
    if (const auto* v = t->get("time_offset_ms")) {
      c.time_offset_s = r.Number(*v, "camera.time_offset_ms") / 1000.0;
    }
    if (const auto* v = t->get("calibration_frame_offset")) {
      c.calibration_frame_offset = r.Integer(*v, "camera.calibration_frame_offset");
    }
    if (const auto* v = t->get("calibration_time_offset_ms")) {
      c.calibration_time_offset_s = r.Number(*v, "camera.calibration_time_offset_ms") / 1000.0;
    }
    if (const auto* v = t->get("rate_ratio")) {
      c.rate_ratio = r.Number(*v, "camera.rate_ratio");
      if (!(std::abs(c.rate_ratio - 1.0) <= 0.05)) {
        r.Fail(v, "camera '" + c.name +
                      "': rate_ratio (the camera's actual frame rate over the session's fps) must "
                      "be within 0.95…1.05");
      }
    }
    if (const auto* v = t->get("timestamps")) {
      c.timestamps = r.Path(*v, "camera.timestamps");
      if (c.frame_offset != 0) {
        r.Fail(v, "camera '" + c.name + "': timestamps and frame_offset exclude each other");
      }
      if (c.rate_ratio != 1.0) {
        r.Fail(v, "camera '" + c.name + "': timestamps and rate_ratio exclude each other");
      }
    }
    s.cameras.push_back(c);
  }
}

// The [model] table (`*mn`) into *out.
void ParseModel(const Reader& r, const toml::node* mn, Session* out) {
  Session& s = *out;
  const toml::table* m = mn->as_table();
  if (m == nullptr) r.Fail(mn, "model must be a table");
  r.OnlyKeys(*m, "[model]", {"builtin", "file", "height"});
  if (const auto* n = m->get("builtin")) {
    s.model_builtin = r.String(*n, "model.builtin");
    if (s.model_builtin != "lower_body") r.Fail(n, "the only built-in model is lower_body");
  }
  if (const auto* n = m->get("file")) s.model_file = r.Path(*n, "model.file");
  if (const auto* n = m->get("height")) {
    s.model_height_m = r.Number(*n, "model.height");
    if (!(s.model_height_m > 0.5 && s.model_height_m < 2.6))
      r.Fail(n, "model.height (m) out of range");
  }
  if (!s.model_builtin.empty() && !s.model_file.empty()) {
    r.Fail(mn, "give either model.builtin or model.file");
  }
}

// The [smoothing] table (`*sn`) into *out.
void ParseSmoothing(const Reader& r, const toml::node* sn, Session* out) {
  Session& s = *out;
  const toml::table* m = sn->as_table();
  if (m == nullptr) r.Fail(sn, "smoothing must be a table");
  r.OnlyKeys(*m, "[smoothing]",
             {"method", "m", "mode", "value", "joint", "max_gap_s", "min_bridge_run"});
  if (const auto* n = m->get("method")) {
    s.smoothing_method = r.String(*n, "smoothing.method");
    static const std::set<std::string> kMethods = {"spline", "butterworth", "fft", "wiener",
                                                   "polynomial"};
    if (!kMethods.count(s.smoothing_method)) r.Fail(n, "unknown smoothing.method");
  }
  if (const auto* n = m->get("m")) {
    s.smoothing_m = r.Integer(*n, "smoothing.m");
    if (s.smoothing_m < 1 || s.smoothing_m > 5) r.Fail(n, "smoothing.m must be 1…5");
  }
  if (const auto* n = m->get("mode")) {
    s.smoothing_mode = r.String(*n, "smoothing.mode");
    static const std::set<std::string> kModes = {"gcv", "variance", "p", "dof", "cutoff"};
    if (!kModes.count(s.smoothing_mode)) r.Fail(n, "unknown smoothing.mode");
  }
  if (const auto* n = m->get("value")) s.smoothing_value = r.Number(*n, "smoothing.value");
  if (const auto* n = m->get("joint")) s.smoothing_joint = r.Bool(*n, "smoothing.joint");
  if (const auto* n = m->get("max_gap_s")) {
    s.smoothing_max_gap_s = r.Number(*n, "smoothing.max_gap_s");
    if (!(s.smoothing_max_gap_s >= 0.0)) r.Fail(n, "smoothing.max_gap_s must be ≥ 0");
  }
  if (const auto* n = m->get("min_bridge_run")) {
    s.smoothing_min_bridge_run = r.Integer(*n, "smoothing.min_bridge_run");
    if (s.smoothing_min_bridge_run < 1) r.Fail(n, "smoothing.min_bridge_run must be ≥ 1");
  }
}

// The [reconstruct] table (`*rn`) into *out.
void ParseReconstruct(const Reader& r, const toml::node* rn, Session* out) {
  Session& s = *out;
  const toml::table* t = rn->as_table();
  if (t == nullptr) r.Fail(rn, "reconstruct must be a table");
  r.OnlyKeys(*t, "[reconstruct]", {"track_tags", "bent_tags"});
  if (const auto* n = t->get("track_tags")) {
    s.reconstruct_track_tags = r.Bool(*n, "reconstruct.track_tags");
  }
  if (const auto* n = t->get("bent_tags")) {
    s.reconstruct_bent_tags = r.Bool(*n, "reconstruct.bent_tags");
  }
}

// The [sync] table (`*sn`) into *out.
void ParseSync(const Reader& r, const toml::node* sn, Session* out) {
  Session& s = *out;
  const toml::table* t = sn->as_table();
  if (t == nullptr) r.Fail(sn, "sync must be a table");
  r.OnlyKeys(*t, "[sync]", {"auto", "max_offset_s"});
  if (const auto* n = t->get("auto")) s.sync_auto = r.Bool(*n, "sync.auto");
  if (const auto* n = t->get("max_offset_s")) {
    s.sync_max_offset_s = r.Number(*n, "sync.max_offset_s");
    if (!(s.sync_max_offset_s > 0.0 && s.sync_max_offset_s <= 600.0)) {
      r.Fail(n, "sync.max_offset_s must be in (0, 600] seconds");
    }
  }
}

// The [diagnose] table (`*dn`) into *out.
void ParseDiagnose(const Reader& r, const toml::node* dn, Session* out) {
  Session& s = *out;
  const toml::table* d = dn->as_table();
  if (d == nullptr) r.Fail(dn, "diagnose must be a table");
  r.OnlyKeys(*d, "[diagnose]", {"fix", "continue_on_systematic"});
  if (const auto* n = d->get("fix")) s.diagnose_fix = r.Bool(*n, "diagnose.fix");
  if (const auto* n = d->get("continue_on_systematic")) {
    s.continue_on_systematic = r.Bool(*n, "diagnose.continue_on_systematic");
  }
}

}  // namespace

std::string Session::SegmentOfTag(int id) const {
  for (const SessionTag& t : tags) {
    if (t.id == id) return t.segment;
  }
  return {};
}

Session ParseSessionToml(std::string_view text, const std::string& path) {
  const toml::table root = internal::ParseTomlText(text, path);
  const fs::path folder = fs::path(path).parent_path();
  Reader r(path, folder);
  Session s;
  s.path = path;
  r.OnlyKeys(root, "the session file",
             {"session", "calibration", "camera", "markers", "model", "smoothing", "reconstruct",
              "sync", "diagnose"});
  const double unit = ParseSessionTable(r, root, path, &s);
  if (const toml::node* cn = root.get("calibration")) ParseCalibration(r, cn, &s);
  ParseCameras(r, root, path, &s);
  if (const toml::node* mn = root.get("markers")) ParseMarkers(r, *mn, unit, &s);
  if (const toml::node* mn = root.get("model")) ParseModel(r, mn, &s);
  if (const toml::node* sn = root.get("smoothing")) ParseSmoothing(r, sn, &s);
  if (const toml::node* rn = root.get("reconstruct")) ParseReconstruct(r, rn, &s);
  if (const toml::node* sn = root.get("sync")) ParseSync(r, sn, &s);
  if (const toml::node* dn = root.get("diagnose")) ParseDiagnose(r, dn, &s);
  return s;
}

Session ReadSessionToml(const std::string& path) {
  return ParseSessionToml(ReadFileToString(path), path);
}

Session ParseMarkerMapToml(std::string_view text, const std::string& path) {
  const toml::table root = internal::ParseTomlText(text, path);
  Reader r(path, fs::path(path).parent_path());
  r.OnlyKeys(root, "the marker-map file", {"length_unit", "markers"});
  double unit = 1.0;
  if (const auto* n = root.get("length_unit")) {
    LengthUnit lu;
    if (!ParseLengthUnit(r.String(*n, "length_unit"), &lu)) {
      r.Fail(n, "unknown length unit (m, cm or mm)");
    }
    unit = MetresPer(lu);
  }
  const toml::node* mn = root.get("markers");
  if (mn == nullptr) throw Error::BadInput(path, "marker-map file: no [markers] table");
  Session s;
  s.path = path;
  ParseMarkers(r, *mn, unit, &s);
  if (s.tags.empty()) throw Error::BadInput(path, "marker-map file: markers.tags lists no tag");
  return s;
}

Session ReadMarkerMapToml(const std::string& path) {
  return ParseMarkerMapToml(ReadFileToString(path), path);
}

std::string SerializeSessionToml(const Session& s, const std::string& relative_to) {
  const fs::path base = fs::path(relative_to).lexically_normal();
  auto rel = [&](const std::string& p) {
    if (p.empty()) return p;
    const fs::path r = fs::path(p).lexically_normal().lexically_relative(base);
    if (!r.empty() && *r.begin() != "..") return r.string();
    return fs::absolute(p).lexically_normal().string();
  };
  std::ostringstream os;
  os << "# kinetrace session (see README, \"Session file\")\n[session]\n";
  if (!s.name.empty()) os << "name = " << TomlString(s.name) << "\n";
  os << "fps = " << TomlFloat(s.fps) << "\nlength_unit = \"m\"\n";
  if (!s.calibration_file.empty() || !s.board_file.empty() || s.world_frame != "camera:0" ||
      s.calibration_frame_step != 1) {
    os << "\n[calibration]\n";
    if (!s.calibration_file.empty()) os << "file = " << TomlString(rel(s.calibration_file)) << "\n";
    if (!s.board_file.empty()) os << "board = " << TomlString(rel(s.board_file)) << "\n";
    os << "world_frame = " << TomlString(s.world_frame) << "\n";
    if (s.calibration_frame_step != 1) os << "frame_step = " << s.calibration_frame_step << "\n";
  }
  for (const SessionCamera& c : s.cameras) {
    os << "\n[[camera]]\nname = " << TomlString(c.name) << "\n";
    if (!c.trial.empty()) os << "trial = " << TomlString(rel(c.trial)) << "\n";
    if (!c.calibration.empty()) os << "calibration = " << TomlString(rel(c.calibration)) << "\n";
    os << "frame_offset = " << c.frame_offset << "\n";
    if (c.time_offset_s != 0.0)
      os << "time_offset_ms = " << TomlFloat(1000.0 * c.time_offset_s) << "\n";
    if (c.rate_ratio != 1.0) os << "rate_ratio = " << TomlFloat(c.rate_ratio) << "\n";
    if (!c.timestamps.empty()) os << "timestamps = " << TomlString(rel(c.timestamps)) << "\n";
    if (c.calibration_frame_offset != 0) {
      os << "calibration_frame_offset = " << c.calibration_frame_offset << "\n";
    }
    if (c.calibration_time_offset_s != 0.0) {
      os << "calibration_time_offset_ms = " << TomlFloat(1000.0 * c.calibration_time_offset_s)
         << "\n";
    }
  }
  if (!s.tags.empty() || s.tag_size_m > 0.0) {
    os << "\n[markers]\nfamily = " << TomlString(s.tag_family)
       << "\ntag_size = " << TomlFloat(s.tag_size_m) << "\nlandmarks = " << TomlString(s.landmarks)
       << "\ntags = [\n";
    for (const SessionTag& t : s.tags) {
      os << "  { id = " << t.id << ", segment = " << TomlString(t.segment) << " },\n";
    }
    os << "]\n";
  }
  if (!s.model_builtin.empty() || !s.model_file.empty()) {
    os << "\n[model]\n";
    if (!s.model_builtin.empty()) {
      os << "builtin = " << TomlString(s.model_builtin)
         << "\nheight = " << TomlFloat(s.model_height_m) << "\n";
    } else {
      os << "file = " << TomlString(rel(s.model_file)) << "\n";
    }
  }
  os << "\n[smoothing]\nmethod = " << TomlString(s.smoothing_method) << "\nm = " << s.smoothing_m
     << "\nmode = " << TomlString(s.smoothing_mode) << "\n";
  if (s.smoothing_value) os << "value = " << TomlFloat(*s.smoothing_value) << "\n";
  os << "joint = " << (s.smoothing_joint ? "true" : "false")
     << "\nmax_gap_s = " << TomlFloat(s.smoothing_max_gap_s)
     << "\nmin_bridge_run = " << s.smoothing_min_bridge_run << "\n";
  os << "\n[reconstruct]\ntrack_tags = " << (s.reconstruct_track_tags ? "true" : "false")
     << "\nbent_tags = " << (s.reconstruct_bent_tags ? "true" : "false") << "\n";
  if (s.sync_auto || s.sync_max_offset_s != 10.0) {
    os << "\n[sync]\nauto = " << (s.sync_auto ? "true" : "false")
       << "\nmax_offset_s = " << TomlFloat(s.sync_max_offset_s) << "\n";
  }
  os << "\n[diagnose]\nfix = " << (s.diagnose_fix ? "true" : "false")
     << "\ncontinue_on_systematic = " << (s.continue_on_systematic ? "true" : "false") << "\n";
  return os.str();
}

void WriteSessionToml(const Session& session, const std::string& path) {
  const std::string folder = fs::path(path).parent_path().string();
  WriteFileAtomically(path, SerializeSessionToml(session, folder.empty() ? "." : folder));
}

}  // namespace kt
