// kinetrace's native body-model TOML: reader and writer.
//
// Outline: the document is parsed by toml++ (which records the line of every node and key),
// then walked table by table. Every table's keys are checked against the keys it may hold, so a
// misspelt key is an error naming the key and its line instead of being ignored. Values are
// converted to SI at this boundary (lengths: divided by UnitsPerMetre(length_unit); angles:
// degrees → radians). The writer emits metres and degrees with round-trip precision.
//
// Unit rule for coordinate functions: a function in the file maps the coordinate's value in
// file units (degrees for rotational coordinates, length_unit for translational ones, unscaled
// for coupled ones) to the axis value in file units (degrees for rotation axes, length_unit for
// translation axes). With q_f = q / u_q and f_f = f / u_a (u = internal units per file unit),
// the internal function is f(q) = u_a · f_f(q / u_q); the parameters convert accordingly.
#include "kinetrace/skeleton/model_toml.h"

#include <toml++/toml.h>

#include <Eigen/Core>
#include <Eigen/LU>
#include <charconv>
#include <climits>
#include <cmath>
#include <initializer_list>
#include <map>
#include <numbers>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/toml_text.h"
#include "kinetrace/core/units.h"

namespace kt::skeleton {
namespace {

constexpr double kRadiansPerDegree = std::numbers::pi / 180.0;
constexpr int kMaxFunctionNesting = 16;

// A linear unit conversion between file values and internal (SI) values. Lengths divide by the
// exact units-per-metre (one rounding); angles multiply by π/180.
struct Conversion {
  double factor = 1.0;
  bool divide = false;
  double ToInternal(double v) const { return divide ? v / factor : v * factor; }
  double ToFile(double v) const { return divide ? v * factor : v / factor; }
};

const Conversion kIdentityConversion{1.0, false};
const Conversion kDegrees{kRadiansPerDegree, false};

Conversion LengthConversion(LengthUnit unit) { return {UnitsPerMetre(unit), true}; }

Conversion CoordinateConversion(Coordinate::Type type, const Conversion& length) {
  switch (type) {
    case Coordinate::Type::kRotational:
      return kDegrees;
    case Coordinate::Type::kTranslational:
      return length;
    case Coordinate::Type::kCoupled:
      return kIdentityConversion;
  }
  return kIdentityConversion;
}

std::string CoordinateTypeName(Coordinate::Type type) {
  switch (type) {
    case Coordinate::Type::kRotational:
      return "rotational";
    case Coordinate::Type::kTranslational:
      return "translational";
    case Coordinate::Type::kCoupled:
      return "coupled";
  }
  return "rotational";
}

// The joint shorthands: each expands to fixed axes driven by its coordinates in order, with
// identity functions (rotations by coordinates in degrees, translations in length_unit).
struct ShorthandAxis {
  JointAxis::Kind kind;
  Eigen::Vector3d axis;
};
const std::map<std::string, std::vector<ShorthandAxis>>& Shorthands() {
  using K = JointAxis::Kind;
  static const std::map<std::string, std::vector<ShorthandAxis>> shorthands = {
      {"weld", {}},
      {"pin", {{K::kRotation, Eigen::Vector3d::UnitZ()}}},
      {"universal",
       {{K::kRotation, Eigen::Vector3d::UnitX()}, {K::kRotation, Eigen::Vector3d::UnitY()}}},
      {"ball",
       {{K::kRotation, Eigen::Vector3d::UnitX()},
        {K::kRotation, Eigen::Vector3d::UnitY()},
        {K::kRotation, Eigen::Vector3d::UnitZ()}}},
      {"free",
       {{K::kRotation, Eigen::Vector3d::UnitX()},
        {K::kRotation, Eigen::Vector3d::UnitY()},
        {K::kRotation, Eigen::Vector3d::UnitZ()},
        {K::kTranslation, Eigen::Vector3d::UnitX()},
        {K::kTranslation, Eigen::Vector3d::UnitY()},
        {K::kTranslation, Eigen::Vector3d::UnitZ()}}},
  };
  return shorthands;
}

Coordinate::Type CoordinateTypeFor(JointAxis::Kind kind) {
  return kind == JointAxis::Kind::kRotation ? Coordinate::Type::kRotational
                                            : Coordinate::Type::kTranslational;
}

// ---------------------------------------------------------------------------------------------
// Reader

class Reader {
 public:
  explicit Reader(const std::string& source) : source_(source) {}

  [[noreturn]] void Fail(const toml::node* node, const std::string& message) const {
    FailAt(node ? static_cast<std::int64_t>(node->source().begin.line) : 0, message);
  }
  [[noreturn]] void FailAt(std::int64_t line, const std::string& message) const {
    if (line > 0) throw Error::BadInputAtLine(source_, line, message);
    throw Error::BadInput(source_, message);
  }

  // Every key of `table` must be in `allowed`.
  void CheckKeys(const toml::table& table, std::initializer_list<std::string_view> allowed,
                 const std::string& where) const {
    for (const auto& [key, node] : table) {
      bool ok = false;
      for (std::string_view a : allowed) ok = ok || key.str() == a;
      if (ok) continue;
      std::string list;
      for (std::string_view a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
      const auto line =
          key.source().begin.line > 0 ? key.source().begin.line : node.source().begin.line;
      FailAt(static_cast<std::int64_t>(line), "unknown key '" + std::string(key.str()) + "' in " +
                                                  where + " (allowed: " + list + ")");
    }
  }

  const toml::node& Required(const toml::table& table, std::string_view key,
                             const std::string& where) const {
    const toml::node* node = table.get(key);
    if (!node) Fail(&table, where + " needs '" + std::string(key) + "'");
    return *node;
  }

  const toml::table& Table(const toml::node& node, const std::string& what) const {
    const toml::table* t = node.as_table();
    if (!t) Fail(&node, what + " must be a table");
    return *t;
  }

  double Number(const toml::node& node, const std::string& what,
                bool allow_infinite = false) const {
    double v;
    if (const auto* f = node.as_floating_point()) {
      v = f->get();
    } else if (const auto* i = node.as_integer()) {
      v = static_cast<double>(i->get());
    } else {
      Fail(&node, what + " must be a number");
    }
    if (std::isnan(v) || (!allow_infinite && !std::isfinite(v))) {
      Fail(&node, what + " must be finite");
    }
    return v;
  }

  std::string String(const toml::node& node, const std::string& what) const {
    const auto* s = node.as_string();
    if (!s) Fail(&node, what + " must be a string");
    return s->get();
  }

  std::string Name(const toml::node& node, const std::string& what) const {
    std::string s = String(node, what);
    if (s.empty()) Fail(&node, what + " must not be empty");
    return s;
  }

  bool Bool(const toml::node& node, const std::string& what) const {
    const auto* b = node.as_boolean();
    if (!b) Fail(&node, what + " must be true or false");
    return b->get();
  }

  const toml::array& Array(const toml::node& node, const std::string& what) const {
    const toml::array* a = node.as_array();
    if (!a) Fail(&node, what + " must be an array");
    return *a;
  }

  std::vector<double> Numbers(const toml::node& node, const std::string& what,
                              std::size_t exact_size = 0, std::size_t min_size = 0,
                              bool allow_infinite = false) const {
    const toml::array& a = Array(node, what);
    if (exact_size > 0 && a.size() != exact_size) {
      Fail(&node, what + " must have " + std::to_string(exact_size) + " values, got " +
                      std::to_string(a.size()));
    }
    if (a.size() < min_size) {
      Fail(&node, what + " needs at least " + std::to_string(min_size) + " values");
    }
    std::vector<double> out;
    out.reserve(a.size());
    for (const toml::node& e : a) out.push_back(Number(e, what, allow_infinite));
    return out;
  }

  Eigen::Vector3d Vector3(const toml::node& node, const std::string& what) const {
    const std::vector<double> v = Numbers(node, what, 3);
    return {v[0], v[1], v[2]};
  }

  // A length 3-vector, converted to metres; overflow in the conversion is an error.
  Eigen::Vector3d Position(const toml::node& node, const std::string& what) const {
    Eigen::Vector3d p = Vector3(node, what);
    for (int i = 0; i < 3; ++i) p[i] = length_.ToInternal(p[i]);
    if (!p.allFinite()) Fail(&node, what + " overflows in metres");
    return p;
  }

  // `rotation_xyz_deg` (body-fixed X-Y-Z angles, degrees) or `rotation_matrix` (3 rows) in
  // `table`; identity when neither is present.
  Eigen::Matrix3d Rotation(const toml::table& table, const std::string& where) const {
    const toml::node* angles = table.get("rotation_xyz_deg");
    const toml::node* matrix = table.get("rotation_matrix");
    if (angles && matrix) {
      Fail(matrix, where + ": give rotation_xyz_deg or rotation_matrix, not both");
    }
    if (angles) {
      return RotationFromBodyFixedXyz(Vector3(*angles, where + " rotation_xyz_deg") *
                                      kRadiansPerDegree);
    }
    if (matrix) {
      const toml::array& rows = Array(*matrix, where + " rotation_matrix");
      if (rows.size() != 3) Fail(matrix, where + " rotation_matrix must have 3 rows");
      Eigen::Matrix3d r;
      for (int i = 0; i < 3; ++i) {
        const Eigen::Vector3d row =
            Vector3(*rows.get(static_cast<std::size_t>(i)), where + " rotation_matrix row");
        r.row(i) = row.transpose();
      }
      if ((r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6 ||
          r.determinant() <= 0.0) {
        Fail(matrix, where + " rotation_matrix is not a rotation (orthonormal, det +1)");
      }
      return r;
    }
    return Eigen::Matrix3d::Identity();
  }

  // A converted function parameter, which must stay finite in internal units.
  double Finite(double v, const toml::table* t, const std::string& what) const {
    if (!std::isfinite(v)) Fail(t, what + ": a parameter overflows in internal units");
    return v;
  }

  RigidTransform Offset(const toml::node& node, const std::string& where) const {
    const toml::table& t = Table(node, where);
    CheckKeys(t, {"translation", "rotation_xyz_deg", "rotation_matrix"}, where);
    RigidTransform x;
    if (const toml::node* tr = t.get("translation")) x.translation = Position(*tr, where);
    x.rotation = Rotation(t, where);
    return x;
  }

  // A coordinate function from its table; `q` and `a` convert the coordinate's and the axis's
  // file units (see the unit rule at the top of the file).
  CoordinateFunction Function(const toml::node& node, const std::string& where, const Conversion& q,
                              const Conversion& a, int depth = 0) const {
    if (depth > kMaxFunctionNesting) Fail(&node, where + ": multipliers nested too deeply");
    const toml::table& t = Table(node, where);
    const std::string type = t.get("type") ? String(*t.get("type"), where + " type") : "linear";
    const std::string what = where + " (" + type + ")";
    try {
      if (type == "linear") {
        CheckKeys(t, {"type", "slope", "intercept"}, what);
        const double slope = t.get("slope") ? Number(*t.get("slope"), what + " slope") : 1.0;
        const double icpt =
            t.get("intercept") ? Number(*t.get("intercept"), what + " intercept") : 0.0;
        return CoordinateFunction::Linear(Finite(a.ToInternal(q.ToFile(slope)), &t, what),
                                          Finite(a.ToInternal(icpt), &t, what));
      }
      if (type == "constant") {
        CheckKeys(t, {"type", "value"}, what);
        const double value = Number(Required(t, "value", what), what + " value");
        return CoordinateFunction::Constant(Finite(a.ToInternal(value), &t, what));
      }
      if (type == "polynomial") {
        CheckKeys(t, {"type", "coefficients"}, what);
        std::vector<double> c =
            Numbers(Required(t, "coefficients", what), what + " coefficients", 0, 1);
        const double per = q.ToFile(1.0);  // file units of the coordinate per internal unit
        for (std::size_t k = 0; k < c.size(); ++k) {
          const double power = static_cast<double>(c.size() - 1 - k);
          c[k] = Finite(a.ToInternal(c[k] * std::pow(per, power)), &t, what);
        }
        return CoordinateFunction::Polynomial(std::move(c));
      }
      if (type == "natural_cubic_spline" || type == "simm_spline") {
        CheckKeys(t, {"type", "x", "y"}, what);
        std::vector<double> x = Numbers(Required(t, "x", what), what + " x");
        std::vector<double> y = Numbers(Required(t, "y", what), what + " y");
        for (double& v : x) v = q.ToInternal(v);
        for (double& v : y) v = a.ToInternal(v);
        return type == "simm_spline"
                   ? CoordinateFunction::SimmSpline(std::move(x), std::move(y))
                   : CoordinateFunction::NaturalCubicSpline(std::move(x), std::move(y));
      }
      if (type == "multiplier") {
        CheckKeys(t, {"type", "scale", "function"}, what);
        const double scale = Number(Required(t, "scale", what), what + " scale");
        CoordinateFunction inner =
            Function(Required(t, "function", what), what + " function", q, a, depth + 1);
        return CoordinateFunction::Multiplier(scale, std::move(inner));
      }
    } catch (const Error& e) {
      if (e.kind() != Error::Kind::kUsage) throw;
      Fail(&t, what + ": " + e.message());
    }
    Fail(t.get("type"), where + ": unknown function type '" + type +
                            "' (constant, linear, polynomial, natural_cubic_spline, simm_spline, "
                            "multiplier)");
  }

  Model Parse(std::string_view text) {
    toml::table doc;
    try {
      doc = toml::parse(text, source_);
    } catch (const toml::parse_error& e) {
      const auto& begin = e.source().begin;
      std::string message = "malformed TOML: " + std::string(e.description());
      if (begin.line > 0) message += " (column " + std::to_string(begin.column) + ")";
      FailAt(static_cast<std::int64_t>(begin.line), message);
    }
    CheckKeys(doc, {"model", "coordinate", "segment", "marker", "tag"}, "the document");

    Model model;
    bool tag_landmarks = false;
    double tag_landmark_weight = 1.0;
    if (const toml::node* m = doc.get("model")) {
      const toml::table& t = Table(*m, "[model]");
      CheckKeys(t, {"name", "length_unit", "tag_landmark_markers", "tag_landmark_weight"},
                "[model]");
      if (const toml::node* n = t.get("name")) model.name = String(*n, "[model] name");
      if (const toml::node* u = t.get("length_unit")) {
        LengthUnit unit;
        if (!u->as_string() || !ParseLengthUnit(u->as_string()->get(), &unit)) {
          Fail(u, "[model] length_unit must be \"m\", \"cm\" or \"mm\"");
        }
        length_ = LengthConversion(unit);
      }
      if (const toml::node* b = t.get("tag_landmark_markers")) {
        tag_landmarks = Bool(*b, "[model] tag_landmark_markers");
      }
      if (const toml::node* w = t.get("tag_landmark_weight")) {
        tag_landmark_weight = Number(*w, "[model] tag_landmark_weight");
        if (tag_landmark_weight < 0.0) Fail(w, "[model] tag_landmark_weight must be ≥ 0");
      }
    }

    for (const toml::table* t : ArrayOfTables(doc, "coordinate")) ParseCoordinate(*t, &model);
    for (const toml::table* t : ArrayOfTables(doc, "segment")) ParseSegment(*t, &model);
    for (const toml::table* t : ArrayOfTables(doc, "marker")) ParseMarker(*t, &model);
    for (const toml::table* t : ArrayOfTables(doc, "tag")) ParseTag(*t, &model);
    if (tag_landmarks) model.AddTagLandmarkMarkers(tag_landmark_weight);
    model.Validate(source_);
    return model;
  }

 private:
  std::vector<const toml::table*> ArrayOfTables(const toml::table& doc, std::string_view key) {
    std::vector<const toml::table*> out;
    const toml::node* node = doc.get(key);
    if (!node) return out;
    const std::string what = "[[" + std::string(key) + "]]";
    const toml::array& a = Array(*node, what);
    out.reserve(a.size());
    for (const toml::node& e : a) out.push_back(&Table(e, what + " entry"));
    return out;
  }

  void ParseCoordinate(const toml::table& t, Model* model) {
    CheckKeys(t, {"name", "type", "default", "range", "clamped", "locked"}, "[[coordinate]]");
    Coordinate c;
    c.name = Name(Required(t, "name", "[[coordinate]]"), "[[coordinate]] name");
    const std::string where = "coordinate '" + c.name + "'";
    if (model->FindCoordinate(c.name) >= 0) Fail(&t, "duplicate coordinate name '" + c.name + "'");
    if (const toml::node* n = t.get("type")) {
      const std::string type = String(*n, where + " type");
      if (type == "rotational") {
        c.type = Coordinate::Type::kRotational;
      } else if (type == "translational") {
        c.type = Coordinate::Type::kTranslational;
      } else if (type == "coupled") {
        c.type = Coordinate::Type::kCoupled;
      } else {
        Fail(n, where + ": type must be rotational, translational or coupled, not '" + type + "'");
      }
    }
    const Conversion conv = CoordinateConversion(c.type, length_);
    if (const toml::node* n = t.get("default")) {
      c.default_value = conv.ToInternal(Number(*n, where + " default"));
      if (!std::isfinite(c.default_value)) Fail(n, where + " default overflows");
    }
    if (const toml::node* n = t.get("range")) {
      const std::vector<double> r = Numbers(*n, where + " range", 2, 0, true);
      c.range_min = conv.ToInternal(r[0]);
      c.range_max = conv.ToInternal(r[1]);
      if (!(c.range_min <= c.range_max)) Fail(n, where + ": range minimum exceeds its maximum");
    }
    if (const toml::node* n = t.get("clamped")) c.clamped = Bool(*n, where + " clamped");
    if (const toml::node* n = t.get("locked")) c.locked = Bool(*n, where + " locked");
    if (c.clamped && (c.default_value < c.range_min || c.default_value > c.range_max)) {
      Fail(&t, where + ": default outside its clamped range");
    }
    model->coordinates.push_back(std::move(c));
  }

  int CoordinateIndex(const toml::node& node, const Model& model, const std::string& what) const {
    const std::string name = Name(node, what);
    const int k = model.FindCoordinate(name);
    if (k < 0) Fail(&node, what + ": unknown coordinate '" + name + "'");
    return k;
  }

  void ParseSegment(const toml::table& t, Model* model) {
    CheckKeys(t, {"name", "parent", "mass_kg", "joint"}, "[[segment]]");
    Segment s;
    s.name = Name(Required(t, "name", "[[segment]]"), "[[segment]] name");
    const std::string where = "segment '" + s.name + "'";
    if (s.name == "ground") Fail(&t, "a segment may not be called 'ground'");
    if (model->FindSegment(s.name) >= 0) Fail(&t, "duplicate segment name '" + s.name + "'");
    const toml::node& parent = Required(t, "parent", where);
    const std::string parent_name = Name(parent, where + " parent");
    if (parent_name != "ground") {
      s.parent = model->FindSegment(parent_name);
      if (s.parent < 0) {
        Fail(&parent, where + ": unknown parent segment '" + parent_name +
                          "' (segments must follow their parent)");
      }
    }
    if (const toml::node* n = t.get("mass_kg")) {
      s.mass_kg = Number(*n, where + " mass_kg");
      if (s.mass_kg < 0.0) Fail(n, where + " mass_kg must be ≥ 0");
    }
    const toml::table& jt = Table(Required(t, "joint", where), where + " joint");
    const std::string jwhere = where + " joint";
    CheckKeys(
        jt, {"name", "type", "source_type", "coordinates", "parent_offset", "child_offset", "axis"},
        jwhere);
    Joint& j = s.joint;
    if (const toml::node* n = jt.get("name")) j.name = String(*n, jwhere + " name");
    const std::string type = jt.get("type") ? String(*jt.get("type"), jwhere + " type") : "custom";
    if (const toml::node* n = jt.get("parent_offset")) {
      j.parent_offset = Offset(*n, jwhere + " parent_offset");
    }
    if (const toml::node* n = jt.get("child_offset")) {
      j.child_offset = Offset(*n, jwhere + " child_offset");
    }
    if (type == "custom") {
      if (const toml::node* n = jt.get("coordinates")) {
        Fail(n, jwhere + ": 'coordinates' is for the shorthand types; a custom joint lists axes");
      }
      if (const toml::node* n = jt.get("axis")) {
        const toml::array& axes = Array(*n, jwhere + " axis");
        for (std::size_t k = 0; k < axes.size(); ++k) {
          j.axes.push_back(ParseAxis(Table(*axes.get(k), jwhere + " axis"),
                                     jwhere + " axis " + std::to_string(k + 1), *model));
        }
      }
    } else {
      const auto it = Shorthands().find(type);
      if (it == Shorthands().end()) {
        Fail(jt.get("type"),
             jwhere + ": unknown type '" + type + "' (custom, pin, universal, ball, free, weld)");
      }
      if (const toml::node* n = jt.get("axis")) {
        Fail(n, jwhere + ": a '" + type + "' joint takes 'coordinates', not axes");
      }
      const std::vector<ShorthandAxis>& expansion = it->second;
      std::vector<const toml::node*> coords;
      if (const toml::node* n = jt.get("coordinates")) {
        for (const toml::node& e : Array(*n, jwhere + " coordinates")) coords.push_back(&e);
      }
      if (coords.size() != expansion.size()) {
        Fail(jt.get("coordinates") ? jt.get("coordinates") : &jt,
             jwhere + ": a '" + type + "' joint needs " + std::to_string(expansion.size()) +
                 " coordinates, got " + std::to_string(coords.size()));
      }
      for (std::size_t k = 0; k < expansion.size(); ++k) {
        JointAxis a;
        a.kind = expansion[k].kind;
        a.axis = expansion[k].axis;
        a.coordinate = CoordinateIndex(*coords[k], *model, jwhere + " coordinates");
        const Coordinate::Type needed = CoordinateTypeFor(a.kind);
        if (model->coordinates[a.coordinate].type != needed) {
          Fail(coords[k], jwhere + ": coordinate '" + model->coordinates[a.coordinate].name +
                              "' must be " + CoordinateTypeName(needed) + " for this axis");
        }
        j.axes.push_back(std::move(a));
      }
    }
    j.type = type;
    if (const toml::node* n = jt.get("source_type")) {
      j.type = Name(*n, jwhere + " source_type");
    }
    model->segments.push_back(std::move(s));
  }

  JointAxis ParseAxis(const toml::table& t, const std::string& where, const Model& model) const {
    CheckKeys(t, {"kind", "axis", "coordinate", "function"}, where);
    JointAxis a;
    const toml::node& kind = Required(t, "kind", where);
    const std::string k = String(kind, where + " kind");
    if (k == "rotation") {
      a.kind = JointAxis::Kind::kRotation;
    } else if (k == "translation") {
      a.kind = JointAxis::Kind::kTranslation;
    } else {
      Fail(&kind, where + ": kind must be rotation or translation, not '" + k + "'");
    }
    const toml::node& axis = Required(t, "axis", where);
    const Eigen::Vector3d v = Vector3(axis, where + " axis");
    const double norm = v.norm();
    if (!(norm > 1e-12) || !std::isfinite(norm)) Fail(&axis, where + ": axis must be non-zero");
    a.axis = v / norm;
    Conversion q = kIdentityConversion;
    if (const toml::node* n = t.get("coordinate")) {
      a.coordinate = CoordinateIndex(*n, model, where + " coordinate");
      q = CoordinateConversion(model.coordinates[a.coordinate].type, length_);
    }
    const Conversion out = a.kind == JointAxis::Kind::kRotation ? kDegrees : length_;
    if (const toml::node* n = t.get("function")) {
      a.function = Function(*n, where + " function", q, out);
    }
    if (a.coordinate < 0 && !a.function.IsConstant()) {
      Fail(&t, where + ": an axis without a coordinate needs a constant function");
    }
    return a;
  }

  void ParseMarker(const toml::table& t, Model* model) {
    CheckKeys(t, {"name", "segment", "location", "weight", "fixed"}, "[[marker]]");
    Marker m;
    m.name = Name(Required(t, "name", "[[marker]]"), "[[marker]] name");
    const std::string where = "marker '" + m.name + "'";
    if (model->FindMarker(m.name) >= 0) Fail(&t, "duplicate marker name '" + m.name + "'");
    const toml::node& seg = Required(t, "segment", where);
    const std::string seg_name = Name(seg, where + " segment");
    if (seg_name != "ground") {
      m.segment = model->FindSegment(seg_name);
      if (m.segment < 0) Fail(&seg, where + ": unknown segment '" + seg_name + "'");
    }
    if (const toml::node* n = t.get("location")) m.location = Position(*n, where + " location");
    if (const toml::node* n = t.get("weight")) {
      m.weight = Number(*n, where + " weight");
      if (m.weight < 0.0) Fail(n, where + " weight must be ≥ 0");
    }
    if (const toml::node* n = t.get("fixed")) m.fixed = Bool(*n, where + " fixed");
    model->markers.push_back(std::move(m));
  }

  void ParseTag(const toml::table& t, Model* model) {
    CheckKeys(
        t,
        {"id", "family", "segment", "size", "translation", "rotation_xyz_deg", "rotation_matrix"},
        "[[tag]]");
    TagAttachment tag;
    const toml::node& id = Required(t, "id", "[[tag]]");
    const auto* i = id.as_integer();
    if (!i || i->get() < 0 || i->get() > INT_MAX) {
      Fail(&id, "[[tag]] id must be a whole number in [0, " + std::to_string(INT_MAX) + "]");
    }
    tag.id = static_cast<int>(i->get());
    const std::string where = "tag " + std::to_string(tag.id);
    for (const TagAttachment& other : model->tags) {
      if (other.id == tag.id) Fail(&id, "duplicate tag id " + std::to_string(tag.id));
    }
    if (const toml::node* n = t.get("family")) tag.family = Name(*n, where + " family");
    const toml::node& seg = Required(t, "segment", where);
    const std::string seg_name = Name(seg, where + " segment");
    tag.segment = model->FindSegment(seg_name);
    if (tag.segment < 0) Fail(&seg, where + ": unknown segment '" + seg_name + "'");
    const toml::node& size = Required(t, "size", where);
    tag.size_m = length_.ToInternal(Number(size, where + " size"));
    if (!(tag.size_m > 0.0) || !std::isfinite(tag.size_m)) {
      Fail(&size, where + " size must be positive");
    }
    if (const toml::node* n = t.get("translation")) {
      tag.pose.translation = Position(*n, where + " translation");
    }
    tag.pose.rotation = Rotation(t, where);
    model->tags.push_back(std::move(tag));
  }

  std::string source_;
  Conversion length_{1.0, true};
};

// ---------------------------------------------------------------------------------------------
// Writer

// The shortest decimal text of the file value `file` that the reader maps back (through
// `to_internal`) to exactly `internal`, so that converted values read back bit for bit and read
// well (−30° rather than −29.999999999999996°); the plain shortest text of `file` when no
// precision achieves it.
template <typename ToInternal>
std::string ExactNum(double file, double internal, ToInternal to_internal) {
  if (!std::isfinite(file)) return TomlFloat(file);
  for (int precision = 1; precision <= 17; ++precision) {
    char buf[64];
    const auto r =
        std::to_chars(buf, buf + sizeof(buf), file, std::chars_format::general, precision);
    double back = 0.0;
    std::from_chars(buf, r.ptr, back);
    if (to_internal(back) == internal) return TomlFloat(back);
  }
  return TomlFloat(file);
}

std::string Out(const Conversion& c, double internal) {
  return ExactNum(c.ToFile(internal), internal, [&c](double v) { return c.ToInternal(v); });
}

std::string List(const std::vector<std::string>& items) {
  std::string out = "[";
  for (std::size_t i = 0; i < items.size(); ++i) out += (i ? ", " : "") + items[i];
  return out + "]";
}

std::string OutList(const Conversion& c, const std::vector<double>& internal) {
  std::vector<std::string> items;
  items.reserve(internal.size());
  for (double v : internal) items.push_back(Out(c, v));
  return List(items);
}

std::string Vec(const Eigen::Vector3d& v) {
  return List({TomlFloat(v.x()), TomlFloat(v.y()), TomlFloat(v.z())});
}

// `key = …` entries of a rotation: body-fixed X-Y-Z degrees when they reproduce the matrix to
// 1e-14, else the matrix itself (near gimbal lock the angles lose precision).
std::string RotationEntry(const Eigen::Matrix3d& r, const std::string& sep) {
  const Eigen::Vector3d rad = BodyFixedXyzFromRotation(r);
  if ((RotationFromBodyFixedXyz(rad) - r).cwiseAbs().maxCoeff() <= 1e-14) {
    return "rotation_xyz_deg" + sep + OutList(kDegrees, {rad.x(), rad.y(), rad.z()});
  }
  std::string out = "rotation_matrix" + sep + "[";
  for (int i = 0; i < 3; ++i) out += (i ? ", " : "") + Vec(r.row(i).transpose());
  return out + "]";
}

std::string OffsetInline(const RigidTransform& x) {
  std::vector<std::string> parts;
  if (!x.translation.isZero(0.0)) parts.push_back("translation = " + Vec(x.translation));
  if (x.rotation != Eigen::Matrix3d::Identity()) parts.push_back(RotationEntry(x.rotation, " = "));
  std::string out = "{ ";
  for (std::size_t i = 0; i < parts.size(); ++i) out += (i ? ", " : "") + parts[i];
  return out + " }";
}

bool IsIdentityTransform(const RigidTransform& x) {
  return x.translation.isZero(0.0) && x.rotation == Eigen::Matrix3d::Identity();
}

// The inline table of a function; the inverse of Reader::Function's conversions.
std::string FunctionInline(const CoordinateFunction& f, const Conversion& q, const Conversion& a) {
  using T = CoordinateFunction::Type;
  switch (f.type()) {
    case T::kConstant:
      return "{ type = \"constant\", value = " + Out(a, f.constant()) + " }";
    case T::kLinear: {
      const std::string slope = ExactNum(q.ToInternal(a.ToFile(f.slope())), f.slope(),
                                         [&](double v) { return a.ToInternal(q.ToFile(v)); });
      return "{ type = \"linear\", slope = " + slope + ", intercept = " + Out(a, f.intercept()) +
             " }";
    }
    case T::kPolynomial: {
      const std::vector<double>& c = f.coefficients();
      const double per_read = q.ToFile(1.0);  // as the reader scales
      const double per = q.ToInternal(1.0);   // internal units per file unit of the coordinate
      std::vector<std::string> items;
      for (std::size_t k = 0; k < c.size(); ++k) {
        const double power = static_cast<double>(c.size() - 1 - k);
        items.push_back(ExactNum(a.ToFile(c[k]) * std::pow(per, power), c[k], [&](double v) {
          return a.ToInternal(v * std::pow(per_read, power));
        }));
      }
      return "{ type = \"polynomial\", coefficients = " + List(items) + " }";
    }
    case T::kNaturalCubicSpline:
    case T::kSimmSpline:
      return "{ type = \"" + f.TypeName() + "\", x = " + OutList(q, f.knots_x()) +
             ", y = " + OutList(a, f.knots_y()) + " }";
    case T::kMultiplier:
      return "{ type = \"multiplier\", scale = " + TomlFloat(f.scale()) +
             ", function = " + FunctionInline(f.inner(), q, a) + " }";
  }
  return "{}";
}

bool IsIdentityFunction(const CoordinateFunction& f) {
  return f.type() == CoordinateFunction::Type::kLinear && f.slope() == 1.0 && f.intercept() == 0.0;
}

// The coordinates of a joint that its shorthand type reproduces exactly, if any.
std::optional<std::vector<int>> ShorthandCoordinates(const Joint& j, const Model& model) {
  const auto it = Shorthands().find(j.type);
  if (it == Shorthands().end() || it->second.size() != j.axes.size()) return std::nullopt;
  std::vector<int> coords;
  for (std::size_t k = 0; k < j.axes.size(); ++k) {
    const JointAxis& a = j.axes[k];
    const ShorthandAxis& s = it->second[k];
    if (a.kind != s.kind || a.axis != s.axis || a.coordinate < 0 ||
        a.coordinate >= static_cast<int>(model.coordinates.size()) ||
        model.coordinates[a.coordinate].type != CoordinateTypeFor(a.kind) ||
        !IsIdentityFunction(a.function)) {
      return std::nullopt;
    }
    coords.push_back(a.coordinate);
  }
  return coords;
}

// The number of leading markers after which the model's markers are exactly what
// AddTagLandmarkMarkers appends (with the weight it used), or nullopt.
std::optional<std::pair<std::size_t, double>> TagLandmarkSplit(const Model& model) {
  if (model.tags.empty()) return std::nullopt;
  const std::size_t landmarks = 5 * model.tags.size();
  if (model.markers.size() < landmarks) return std::nullopt;
  const std::size_t keep = model.markers.size() - landmarks;
  Model probe;
  probe.segments = model.segments;
  probe.tags = model.tags;
  probe.markers.assign(model.markers.begin(),
                       model.markers.begin() + static_cast<std::ptrdiff_t>(keep));
  const double weight = model.markers[keep].weight;
  probe.AddTagLandmarkMarkers(weight);
  if (probe.markers.size() != model.markers.size()) return std::nullopt;
  for (std::size_t i = keep; i < model.markers.size(); ++i) {
    const Marker& a = probe.markers[i];
    const Marker& b = model.markers[i];
    if (a.name != b.name || a.segment != b.segment || a.location != b.location ||
        a.weight != b.weight || a.fixed != b.fixed) {
      return std::nullopt;
    }
  }
  return std::make_pair(keep, weight);
}

std::string SegmentName(const Model& model, int index) {
  return index < 0 ? "ground" : model.segments.at(static_cast<std::size_t>(index)).name;
}

}  // namespace

Model ParseModelToml(std::string_view text, const std::string& source) {
  return Reader(source).Parse(text);
}

Model ReadModelToml(const std::string& path) {
  return ParseModelToml(ReadFileToString(path), path);
}

std::string SerializeModelToml(const Model& model) {
  model.Validate("(model to serialise)");
  const Conversion metres{1.0, true};
  const auto landmark_split = TagLandmarkSplit(model);
  std::string out;
  out += "# kinetrace body model: lengths in metres, angles in degrees.\n";
  out += "[model]\n";
  out += "name = " + TomlString(model.name) + "\n";
  out += "length_unit = \"m\"\n";
  if (landmark_split) {
    out += "tag_landmark_markers = true  # centre + 4 corners of every tag become markers\n";
    out += "tag_landmark_weight = " + TomlFloat(landmark_split->second) + "\n";
  }

  for (const Coordinate& c : model.coordinates) {
    const Conversion conv = CoordinateConversion(c.type, metres);
    out += "\n[[coordinate]]\n";
    out += "name = " + TomlString(c.name) + "\n";
    out += "type = \"" + CoordinateTypeName(c.type) + "\"\n";
    out += "default = " + Out(conv, c.default_value) + "\n";
    if (c.range_min != Coordinate{}.range_min || c.range_max != Coordinate{}.range_max) {
      out += "range = " + OutList(conv, {c.range_min, c.range_max}) + "\n";
    }
    out += std::string("clamped = ") + (c.clamped ? "true" : "false") + "\n";
    out += std::string("locked = ") + (c.locked ? "true" : "false") + "\n";
  }

  for (const Segment& s : model.segments) {
    const Joint& j = s.joint;
    out += "\n[[segment]]\n";
    out += "name = " + TomlString(s.name) + "\n";
    out += "parent = " + TomlString(SegmentName(model, s.parent)) + "\n";
    if (s.mass_kg != 0.0) out += "mass_kg = " + TomlFloat(s.mass_kg) + "\n";
    out += "[segment.joint]\n";
    out += "name = " + TomlString(j.name) + "\n";
    const auto shorthand = ShorthandCoordinates(j, model);
    if (shorthand) {
      out += "type = " + TomlString(j.type) + "\n";
      out += "coordinates = [";
      for (std::size_t k = 0; k < shorthand->size(); ++k) {
        out += (k ? ", " : "") + TomlString(model.coordinates[(*shorthand)[k]].name);
      }
      out += "]\n";
    } else {
      out += "type = \"custom\"\n";
      if (j.type != "custom") out += "source_type = " + TomlString(j.type) + "\n";
    }
    if (!IsIdentityTransform(j.parent_offset)) {
      out += "parent_offset = " + OffsetInline(j.parent_offset) + "\n";
    }
    if (!IsIdentityTransform(j.child_offset)) {
      out += "child_offset = " + OffsetInline(j.child_offset) + "\n";
    }
    if (shorthand) continue;
    for (const JointAxis& a : j.axes) {
      const bool rot = a.kind == JointAxis::Kind::kRotation;
      out += "[[segment.joint.axis]]\n";
      out += std::string("kind = ") + (rot ? "\"rotation\"" : "\"translation\"") + "\n";
      out += "axis = " + Vec(a.axis) + "\n";
      Conversion q = kIdentityConversion;
      if (a.coordinate >= 0) {
        const Coordinate& c = model.coordinates[static_cast<std::size_t>(a.coordinate)];
        out += "coordinate = " + TomlString(c.name) + "\n";
        q = CoordinateConversion(c.type, metres);
      }
      const Conversion v = rot ? kDegrees : metres;
      if (!(a.coordinate >= 0 && IsIdentityFunction(a.function) && q.factor == v.factor &&
            q.divide == v.divide)) {
        out += "function = " + FunctionInline(a.function, q, v) + "\n";
      }
    }
  }

  const std::size_t explicit_markers =
      landmark_split ? landmark_split->first : model.markers.size();
  for (std::size_t i = 0; i < explicit_markers; ++i) {
    const Marker& m = model.markers[i];
    out += "\n[[marker]]\n";
    out += "name = " + TomlString(m.name) + "\n";
    out += "segment = " + TomlString(SegmentName(model, m.segment)) + "\n";
    out += "location = " + Vec(m.location) + "\n";
    out += "weight = " + TomlFloat(m.weight) + "\n";
    if (m.fixed) out += "fixed = true\n";
  }

  for (const TagAttachment& t : model.tags) {
    out += "\n[[tag]]\n";
    out += "id = " + std::to_string(t.id) + "\n";
    out += "family = " + TomlString(t.family) + "\n";
    out += "segment = " + TomlString(SegmentName(model, t.segment)) + "\n";
    out += "size = " + TomlFloat(t.size_m) + "\n";
    out += "translation = " + Vec(t.pose.translation) + "\n";
    out += RotationEntry(t.pose.rotation, " = ") + "\n";
  }
  return out;
}

void WriteModelToml(const Model& model, const std::string& path) {
  WriteFileAtomically(path, SerializeModelToml(model));
}

}  // namespace kt::skeleton
