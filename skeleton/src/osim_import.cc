#include "kinetrace/skeleton/osim_import.h"

#include <Eigen/Core>
#include <charconv>
#include <cmath>
#include <cstring>
#include <initializer_list>
#include <map>
#include <pugixml.hpp>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "osim_xml.h"

namespace kt::skeleton {
namespace {

using osim_xml::Bool;
using osim_xml::Fail;
using osim_xml::FiniteNumber;
using osim_xml::FiniteNumbers;
using osim_xml::Text;
using osim_xml::Words;

// MultiplierFunctions nest; deeper nesting than this is refused (no real model comes close).
constexpr int kMaxFunctionDepth = 16;

bool IsFunctionType(std::string_view t) {
  return t == "Constant" || t == "LinearFunction" || t == "PolynomialFunction" ||
         t == "NaturalCubicSpline" || t == "SimmSpline" || t == "MultiplierFunction";
}

// All element children.
std::vector<pugi::xml_node> Elements(pugi::xml_node node) {
  std::vector<pugi::xml_node> out;
  for (pugi::xml_node c = node.first_child(); c; c = c.next_sibling()) {
    if (c.type() == pugi::node_element) out.push_back(c);
  }
  return out;
}

// The element objects of an OpenSim Set (<XSet><objects>…</objects></XSet>).
std::vector<pugi::xml_node> SetObjects(pugi::xml_node set) {
  return set ? Elements(set.child("objects")) : std::vector<pugi::xml_node>{};
}

// "54 Thelen2003Muscle, 2 CoordinateActuator" for the element kinds of `objects` (first-seen
// order); empty when there are none.
std::string CountKinds(const std::vector<pugi::xml_node>& objects) {
  std::vector<std::pair<std::string, int>> kinds;
  for (pugi::xml_node o : objects) {
    bool found = false;
    for (auto& [k, n] : kinds) {
      if (k == o.name()) {
        ++n;
        found = true;
        break;
      }
    }
    if (!found) kinds.emplace_back(o.name(), 1);
  }
  std::string out;
  for (const auto& [k, n] : kinds) {
    if (!out.empty()) out += ", ";
    out += std::to_string(n) + " " + k;
  }
  return out;
}

// The last component of an OpenSim component path ("/bodyset/femur_r", "../femur_r",
// "femur_r_offset" → "femur_r", "femur_r", "femur_r_offset").
std::string LastComponent(std::string_view path) {
  path = osim_xml::Trim(path);
  while (!path.empty() && path.back() == '/') path.remove_suffix(1);
  const std::size_t slash = path.rfind('/');
  return std::string(slash == std::string_view::npos ? path : path.substr(slash + 1));
}

// The first present child among the given names (4.0 spellings and the 3.x "_connectee_name"
// variants of socket properties).
pugi::xml_node FirstChild(pugi::xml_node node, std::initializer_list<const char*> names) {
  for (const char* n : names) {
    if (pugi::xml_node c = node.child(n)) return c;
  }
  return {};
}

RigidTransform Transform(const Eigen::Vector3d& translation, const Eigen::Vector3d& angles) {
  return {RotationFromBodyFixedXyz(angles), translation};
}

class Importer {
 public:
  Importer(std::string_view xml, const std::string& source) : source_(source) {
    osim_xml::LoadXml(xml, source, &doc_);
  }

  OsimModel Run();

 private:
  struct BodyRecord {
    std::string name;
    pugi::xml_node node;
    double mass = 0.0;
  };
  struct JointRecord {
    pugi::xml_node node;  // the joint element (<CustomJoint …>)
    std::string type;
    std::string name;
    int parent = -1;  // body index, −1 = ground
    int child = -1;   // body index
    RigidTransform parent_offset;
    RigidTransform child_offset;
    std::vector<int> coordinates;  // model coordinate indices, in the joint's order
  };

  [[noreturn]] void Fail(pugi::xml_node n, const std::string& what) const {
    osim_xml::Fail(source_, n, what);
  }
  Eigen::Vector3d Vec3(pugi::xml_node n, const char* child, bool required) const;
  // Body index by name; −1 for ground; Fail when absent.
  int BodyIndex(pugi::xml_node where, const std::string& name, const char* role) const;

  void ReadBodies();
  void ReadJoints40();
  void ReadJoints2x();
  // The body frame of a 4.0 joint socket (frame path `path`, resolved through the joint's
  // PhysicalOffsetFrames): the body index and the frame's pose in that body.
  std::pair<int, RigidTransform> ResolveJointFrame(pugi::xml_node joint, pugi::xml_node socket);
  void ReadCoordinates(JointRecord* joint);
  void ReadAxes(const JointRecord& joint, Joint* out);
  void ReadSpatialTransform(const JointRecord& joint, Joint* out);
  CoordinateFunction ReadFunction(pugi::xml_node f, const std::string& joint, int depth) const;
  // The function element of a TransformAxis or MultiplierFunction: a <function> wrapper's only
  // element child, or a direct child that is a function (by type, or by name="function").
  pugi::xml_node FindFunction(pugi::xml_node holder) const;
  std::vector<int> BuildOrder() const;
  void ReadMarkers(Model* model);
  void ReportIgnored();

  std::string source_;
  pugi::xml_document doc_;
  pugi::xml_node model_node_;
  bool format40_ = false;
  std::string ground_name_ = "ground";
  std::vector<BodyRecord> bodies_;
  std::map<std::string, int> body_index_;
  std::vector<JointRecord> joints_;
  std::vector<Coordinate> coordinates_;
  std::vector<bool> coordinate_typed_;  // motion_type given in the file
  std::vector<bool> used_by_rotation_, used_by_translation_;
  std::map<std::string, int> coordinate_index_;
  std::vector<int> segment_of_;  // body index → segment index
  OsimImportReport report_;
};

Eigen::Vector3d Importer::Vec3(pugi::xml_node n, const char* child, bool required) const {
  pugi::xml_node c = n.child(child);
  if (!c) {
    if (required) Fail(n, std::string("missing <") + child + ">");
    return Eigen::Vector3d::Zero();
  }
  const std::vector<double> v = FiniteNumbers(source_, c, 3);
  return {v[0], v[1], v[2]};
}

int Importer::BodyIndex(pugi::xml_node where, const std::string& name, const char* role) const {
  if (name == ground_name_ || name == "ground") return -1;
  const auto it = body_index_.find(name);
  if (it == body_index_.end()) {
    Fail(where, std::string(role) + " body '" + name + "' is not in the BodySet");
  }
  return it->second;
}

void Importer::ReadBodies() {
  pugi::xml_node set = model_node_.child("BodySet");
  if (!set) Fail(model_node_, "no <BodySet>");
  for (pugi::xml_node b : SetObjects(set)) {
    if (std::strcmp(b.name(), "Body") != 0) {
      Fail(b, std::string("unsupported body type <") + b.name() + ">");
    }
    BodyRecord r;
    r.name = b.attribute("name").value();
    r.node = b;
    if (r.name.empty()) Fail(b, "body without a name");
    if (r.name == ground_name_ || r.name == "ground") {
      if (format40_) Fail(b, "a body may not be called '" + r.name + "' in the 4.0 format");
      // 2.x: the ground body; it must not have a joint.
      if (pugi::xml_node j = b.child("Joint"); j && !Elements(j).empty()) {
        Fail(j, "the ground body has a joint");
      }
      continue;
    }
    if (pugi::xml_node m = b.child("mass")) {
      r.mass = FiniteNumber(source_, m);
      if (r.mass < 0.0) Fail(m, "negative mass");
    }
    if (!body_index_.emplace(r.name, static_cast<int>(bodies_.size())).second) {
      Fail(b, "duplicate body name '" + r.name + "'");
    }
    bodies_.push_back(std::move(r));
  }
}

std::pair<int, RigidTransform> Importer::ResolveJointFrame(pugi::xml_node joint,
                                                           pugi::xml_node socket) {
  const std::vector<pugi::xml_node> frames = Elements(joint.child("frames"));
  std::string path(Text(socket));
  pugi::xml_node where = socket;
  RigidTransform pose;  // of the socket's frame in the frame reached so far
  pugi::xml_node current;
  // Each step moves to the parent of an offset frame; more steps than frames means a cycle.
  for (std::size_t step = 0; step <= frames.size(); ++step) {
    const std::string name = LastComponent(path);
    if (name.empty() || name == "..") Fail(where, "cannot resolve frame path '" + path + "'");
    // An absolute /bodyset/… or /ground path, or a relative path that names no frame of this
    // joint, denotes a body.
    const bool body_path = path.find("bodyset/") != std::string::npos || path == "/" + name;
    pugi::xml_node frame;
    if (!body_path) {
      for (pugi::xml_node f : frames) {
        if (f != current && name == f.attribute("name").value()) frame = f;
      }
    }
    if (!frame) return {BodyIndex(where, name, "frame"), pose};
    if (std::strcmp(frame.name(), "PhysicalOffsetFrame") != 0) {
      Fail(frame, std::string("unsupported frame type <") + frame.name() + ">");
    }
    pose = Transform(Vec3(frame, "translation", false), Vec3(frame, "orientation", false)) * pose;
    pugi::xml_node parent = FirstChild(frame, {"socket_parent", "socket_parent_connectee_name"});
    if (!parent) Fail(frame, "no <socket_parent>");
    path = std::string(Text(parent));
    where = parent;
    current = frame;
  }
  Fail(socket, "the offset frames of this joint form a cycle");
}

void Importer::ReadJoints40() {
  pugi::xml_node set = model_node_.child("JointSet");
  for (pugi::xml_node j : SetObjects(set)) {
    JointRecord r;
    r.node = j;
    r.type = j.name();
    r.name = j.attribute("name").value();
    if (r.name.empty()) Fail(j, "joint without a name");
    pugi::xml_node ps =
        FirstChild(j, {"socket_parent_frame", "socket_parent_frame_connectee_name"});
    pugi::xml_node cs = FirstChild(j, {"socket_child_frame", "socket_child_frame_connectee_name"});
    if (!ps) Fail(j, "no <socket_parent_frame>");
    if (!cs) Fail(j, "no <socket_child_frame>");
    auto [parent, parent_offset] = ResolveJointFrame(j, ps);
    auto [child, child_offset] = ResolveJointFrame(j, cs);
    if (child < 0) Fail(cs, "a joint whose child is ground (reversed joint) is not supported");
    r.parent = parent;
    r.child = child;
    r.parent_offset = parent_offset;
    r.child_offset = child_offset;
    joints_.push_back(std::move(r));
  }
}

void Importer::ReadJoints2x() {
  for (std::size_t b = 0; b < bodies_.size(); ++b) {
    pugi::xml_node holder = bodies_[b].node.child("Joint");
    const std::vector<pugi::xml_node> inside =
        holder ? Elements(holder) : std::vector<pugi::xml_node>{};
    if (inside.empty()) Fail(bodies_[b].node, "body has no joint");
    if (inside.size() > 1) Fail(holder, "more than one joint inside <Joint>");
    pugi::xml_node j = inside[0];
    JointRecord r;
    r.node = j;
    r.type = j.name();
    r.name = j.attribute("name").value();
    if (r.name.empty()) Fail(j, "joint without a name");
    pugi::xml_node pb = j.child("parent_body");
    if (!pb) Fail(j, "no <parent_body>");
    r.parent = BodyIndex(pb, std::string(Text(pb)), "parent");
    r.child = static_cast<int>(b);
    r.parent_offset =
        Transform(Vec3(j, "location_in_parent", false), Vec3(j, "orientation_in_parent", false));
    r.child_offset = Transform(Vec3(j, "location", false), Vec3(j, "orientation", false));
    if (pugi::xml_node rev = j.child("reverse"); rev && Bool(source_, rev)) {
      Fail(rev, "reversed joints are not supported");
    }
    joints_.push_back(std::move(r));
  }
}

void Importer::ReadCoordinates(JointRecord* joint) {
  std::vector<pugi::xml_node> list;
  if (pugi::xml_node c = joint->node.child("coordinates")) {
    list = Elements(c);  // 4.0
  } else if (pugi::xml_node s = joint->node.child("CoordinateSet")) {
    list = SetObjects(s);  // 2.x / 3.x
  }
  for (pugi::xml_node c : list) {
    if (std::strcmp(c.name(), "Coordinate") != 0) {
      Fail(c, std::string("unexpected <") + c.name() + "> among the coordinates");
    }
    Coordinate coord;
    coord.name = c.attribute("name").value();
    if (coord.name.empty()) Fail(c, "coordinate without a name");
    bool typed = false;
    if (pugi::xml_node mt = c.child("motion_type")) {
      const std::string_view t = Text(mt);
      typed = true;
      if (t == "rotational") {
        coord.type = Coordinate::Type::kRotational;
      } else if (t == "translational") {
        coord.type = Coordinate::Type::kTranslational;
      } else if (t == "coupled") {
        coord.type = Coordinate::Type::kCoupled;
      } else {
        Fail(mt, "unknown motion_type '" + std::string(t) + "'");
      }
    }
    if (pugi::xml_node d = c.child("default_value")) coord.default_value = FiniteNumber(source_, d);
    if (pugi::xml_node rg = c.child("range")) {
      const std::vector<double> v = osim_xml::Numbers(source_, rg);
      if (v.size() != 2 || std::isnan(v[0]) || std::isnan(v[1]) || v[0] > v[1]) {
        Fail(rg, "range must be two numbers min ≤ max");
      }
      coord.range_min = v[0];
      coord.range_max = v[1];
    }
    if (pugi::xml_node cl = c.child("clamped")) coord.clamped = Bool(source_, cl);
    if (pugi::xml_node lk = c.child("locked")) coord.locked = Bool(source_, lk);
    if (pugi::xml_node pr = c.child("prescribed"); pr && Bool(source_, pr)) {
      report_.ignored.push_back("Coordinate " + coord.name +
                                ": prescribed function ignored (treated as free)");
    }
    const int index = static_cast<int>(coordinates_.size());
    if (!coordinate_index_.emplace(coord.name, index).second) {
      Fail(c, "duplicate coordinate name '" + coord.name + "'");
    }
    coordinates_.push_back(std::move(coord));
    coordinate_typed_.push_back(typed);
    used_by_rotation_.push_back(false);
    used_by_translation_.push_back(false);
    joint->coordinates.push_back(index);
  }
}

pugi::xml_node Importer::FindFunction(pugi::xml_node holder) const {
  pugi::xml_node found;
  for (pugi::xml_node c : Elements(holder)) {
    pugi::xml_node f;
    if (std::strcmp(c.name(), "function") == 0) {
      const std::vector<pugi::xml_node> inner = Elements(c);
      if (inner.size() != 1) Fail(c, "<function> must hold exactly one function element");
      f = inner[0];
    } else if (IsFunctionType(c.name()) ||
               std::strcmp(c.attribute("name").value(), "function") == 0) {
      f = c;
    } else {
      continue;
    }
    if (found) Fail(holder, "more than one function");
    found = f;
  }
  return found;
}

CoordinateFunction Importer::ReadFunction(pugi::xml_node f, const std::string& joint,
                                          int depth) const {
  const std::string type = f.name();
  auto need = [&](const char* child) {
    pugi::xml_node c = f.child(child);
    if (!c) Fail(f, type + " without <" + child + ">");
    return c;
  };
  try {
    if (type == "Constant")
      return CoordinateFunction::Constant(FiniteNumber(source_, need("value")));
    if (type == "LinearFunction") {
      const std::vector<double> c = FiniteNumbers(source_, need("coefficients"), 2);
      return CoordinateFunction::Linear(c[0], c[1]);
    }
    if (type == "PolynomialFunction") {
      pugi::xml_node cn = need("coefficients");
      std::vector<double> c = osim_xml::Numbers(source_, cn);
      if (c.empty()) Fail(cn, "no coefficients");
      for (double v : c) {
        if (!std::isfinite(v)) Fail(cn, "coefficients must be finite");
      }
      return CoordinateFunction::Polynomial(std::move(c));
    }
    if (type == "NaturalCubicSpline" || type == "SimmSpline") {
      std::vector<double> x = osim_xml::Numbers(source_, need("x"));
      std::vector<double> y = osim_xml::Numbers(source_, need("y"));
      return type == "SimmSpline"
                 ? CoordinateFunction::SimmSpline(std::move(x), std::move(y))
                 : CoordinateFunction::NaturalCubicSpline(std::move(x), std::move(y));
    }
    if (type == "MultiplierFunction") {
      if (depth >= kMaxFunctionDepth) Fail(f, "MultiplierFunctions nested too deeply");
      double scale = 1.0;
      if (pugi::xml_node s = f.child("scale")) scale = FiniteNumber(source_, s);
      pugi::xml_node inner = FindFunction(f);
      if (!inner) Fail(f, "MultiplierFunction without an inner function");
      return CoordinateFunction::Multiplier(scale, ReadFunction(inner, joint, depth + 1));
    }
  } catch (const Error& e) {
    if (e.kind() == Error::Kind::kUsage) Fail(f, e.message());  // spline knot problems
    throw;
  }
  Fail(f, "unsupported function type '" + type + "' in joint '" + joint + "'");
}

void Importer::ReadSpatialTransform(const JointRecord& joint, Joint* out) {
  pugi::xml_node st = joint.node.child("SpatialTransform");
  if (!st) Fail(joint.node, "CustomJoint without <SpatialTransform>");
  static constexpr const char* kNames[6] = {"rotation1",    "rotation2",    "rotation3",
                                            "translation1", "translation2", "translation3"};
  pugi::xml_node slots[6];
  for (pugi::xml_node ta : Elements(st)) {
    if (std::strcmp(ta.name(), "TransformAxis") != 0) {
      Fail(ta, std::string("unexpected <") + ta.name() + "> in SpatialTransform");
    }
    int slot = -1;
    for (int k = 0; k < 6; ++k) {
      if (std::strcmp(ta.attribute("name").value(), kNames[k]) == 0) slot = k;
    }
    if (slot < 0) Fail(ta, "TransformAxis name must be rotation1..3 or translation1..3");
    if (slots[slot]) Fail(ta, "duplicate TransformAxis");
    slots[slot] = ta;
  }
  for (int k = 0; k < 6; ++k) {
    pugi::xml_node ta = slots[k];
    if (!ta) continue;  // OpenSim's default: no motion along this axis
    const bool rotation = k < 3;
    JointAxis axis;
    axis.kind = rotation ? JointAxis::Kind::kRotation : JointAxis::Kind::kTranslation;
    const Eigen::Vector3d a = Vec3(ta, "axis", true);
    const std::vector<std::string> names = Words(ta.child("coordinates"));
    if (names.size() > 1) {
      Fail(ta, "driven by " + std::to_string(names.size()) +
                   " coordinates; kinetrace represents functions of one coordinate only");
    }
    pugi::xml_node fn = FindFunction(ta);
    if (!fn) Fail(ta, "TransformAxis without a function");
    axis.function = ReadFunction(fn, joint.name, 0);
    if (names.size() == 1) {
      const auto it = coordinate_index_.find(names[0]);
      if (it == coordinate_index_.end()) Fail(ta, "unknown coordinate '" + names[0] + "'");
      axis.coordinate = it->second;
    } else if (!axis.function.IsConstant()) {
      Fail(ta, "an axis without a coordinate needs a constant function");
    }
    const double norm = a.norm();
    if (norm == 0.0) {
      // OpenSim writes 0 0 0 for unused axes. A translation along it is zero whatever the
      // function; a rotation is only meaningful when its angle is identically zero.
      if (rotation && !(axis.function.IsConstant() && axis.function(0.0) == 0.0)) {
        Fail(ta, "rotation about a zero axis");
      }
      continue;
    }
    axis.axis = a / norm;
    if (axis.coordinate >= 0) {
      (rotation ? used_by_rotation_ : used_by_translation_)[axis.coordinate] = true;
    }
    out->axes.push_back(std::move(axis));
  }
}

void Importer::ReadAxes(const JointRecord& joint, Joint* out) {
  if (joint.type == "CustomJoint") {
    ReadSpatialTransform(joint, out);
    return;
  }
  using Kind = JointAxis::Kind;
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX(), y = Eigen::Vector3d::UnitY(),
                        z = Eigen::Vector3d::UnitZ();
  std::vector<std::pair<Kind, Eigen::Vector3d>> layout;
  if (joint.type == "WeldJoint") {
  } else if (joint.type == "PinJoint") {
    layout = {{Kind::kRotation, z}};
  } else if (joint.type == "SliderJoint") {
    layout = {{Kind::kTranslation, x}};
  } else if (joint.type == "UniversalJoint") {
    layout = {{Kind::kRotation, x}, {Kind::kRotation, y}};
  } else if (joint.type == "PlanarJoint") {
    layout = {{Kind::kRotation, z}, {Kind::kTranslation, x}, {Kind::kTranslation, y}};
  } else if (joint.type == "BallJoint" || joint.type == "GimbalJoint") {
    layout = {{Kind::kRotation, x}, {Kind::kRotation, y}, {Kind::kRotation, z}};
  } else if (joint.type == "FreeJoint") {
    layout = {{Kind::kRotation, x},    {Kind::kRotation, y},    {Kind::kRotation, z},
              {Kind::kTranslation, x}, {Kind::kTranslation, y}, {Kind::kTranslation, z}};
  } else {
    Fail(joint.node, "unsupported joint type '" + joint.type + "'");
  }
  if (joint.coordinates.size() != layout.size()) {
    Fail(joint.node, joint.type + " needs " + std::to_string(layout.size()) +
                         " coordinates, found " + std::to_string(joint.coordinates.size()));
  }
  for (std::size_t k = 0; k < layout.size(); ++k) {
    JointAxis a;
    a.kind = layout[k].first;
    a.axis = layout[k].second;
    a.coordinate = joint.coordinates[k];
    (a.kind == Kind::kRotation ? used_by_rotation_ : used_by_translation_)[a.coordinate] = true;
    out->axes.push_back(std::move(a));
  }
}

std::vector<int> Importer::BuildOrder() const {
  const int n = static_cast<int>(bodies_.size());
  // joint_of[b]: the joint whose child is body b.
  std::vector<int> joint_of(n, -1);
  for (std::size_t j = 0; j < joints_.size(); ++j) {
    const int c = joints_[j].child;
    if (joint_of[c] >= 0) {
      Fail(joints_[j].node, "body '" + bodies_[c].name +
                                "' is the child of two joints (closed loops are not supported)");
    }
    joint_of[c] = static_cast<int>(j);
  }
  std::vector<std::vector<int>> children(n + 1);  // index n = ground
  for (int b = 0; b < n; ++b) {
    if (joint_of[b] < 0) Fail(bodies_[b].node, "body is not connected by any joint");
    const int p = joints_[joint_of[b]].parent;
    children[p < 0 ? n : p].push_back(b);
  }
  // Depth-first preorder from ground, children in document order (iterative).
  std::vector<int> order;
  std::vector<int> stack(children[n].rbegin(), children[n].rend());
  std::vector<bool> seen(n, false);
  while (!stack.empty()) {
    const int b = stack.back();
    stack.pop_back();
    if (seen[b]) continue;
    seen[b] = true;
    order.push_back(b);
    for (auto it = children[b].rbegin(); it != children[b].rend(); ++it) stack.push_back(*it);
  }
  if (static_cast<int>(order.size()) != n) {
    // Every body has exactly one parent, so the unreached ones lie on a cycle.
    for (int b = 0; b < n; ++b) {
      if (seen[b]) continue;
      // Walking up n steps from an unreached body lands on the cycle it hangs from.
      int start = b;
      for (int step = 0; step < n; ++step) start = joints_[joint_of[start]].parent;
      std::string chain = bodies_[start].name;
      for (int cur = joints_[joint_of[start]].parent;; cur = joints_[joint_of[cur]].parent) {
        chain += " → " + bodies_[cur].name;
        if (cur == start) break;
      }
      Fail(joints_[joint_of[start]].node, "cyclic parent chain " + chain);
    }
  }
  return order;
}

void Importer::ReadMarkers(Model* model) {
  pugi::xml_node set = model_node_.child("MarkerSet");
  std::vector<pugi::xml_node> others;
  std::set<std::string> marker_names;
  for (pugi::xml_node m : SetObjects(set)) {
    if (std::strcmp(m.name(), "Marker") != 0) {
      others.push_back(m);
      continue;
    }
    Marker marker;
    marker.name = m.attribute("name").value();
    if (marker.name.empty()) Fail(m, "marker without a name");
    pugi::xml_node body =
        FirstChild(m, {"socket_parent_frame", "socket_parent_frame_connectee_name", "body"});
    if (!body) Fail(m, "marker without <socket_parent_frame> or <body>");
    const std::string name = LastComponent(Text(body));
    if (name == ground_name_ || name == "ground") {
      marker.segment = -1;
    } else {
      const auto it = body_index_.find(name);
      if (it == body_index_.end())
        Fail(body, "marker on body '" + name + "', which is not in the model");
      marker.segment = segment_of_[it->second];
    }
    marker.location = Vec3(m, "location", true);
    if (pugi::xml_node f = m.child("fixed")) marker.fixed = Bool(source_, f);
    if (!marker_names.insert(marker.name).second) {
      Fail(m, "duplicate marker name '" + marker.name + "'");
    }
    model->markers.push_back(std::move(marker));
  }
  if (!others.empty()) report_.ignored.push_back("MarkerSet: " + CountKinds(others) + " ignored");
}

void Importer::ReportIgnored() {
  for (pugi::xml_node c : Elements(model_node_)) {
    const std::string name = c.name();
    if (name == "BodySet" || name == "JointSet" || name == "MarkerSet") continue;
    const bool is_set = name.size() > 3 && name.compare(name.size() - 3, 3, "Set") == 0;
    std::vector<pugi::xml_node> objects;
    if (is_set) {
      objects = SetObjects(c);
    } else if (name == "components") {
      objects = Elements(c);
    } else {
      continue;  // credits, units, gravity, defaults, Ground, …: no effect on kinematics
    }
    if (objects.empty()) continue;
    std::string line = name + ": " + CountKinds(objects) + " ignored";
    if (name == "ConstraintSet") line += " (kinematic constraints are not enforced)";
    report_.ignored.push_back(std::move(line));
  }
  // Per-body sets: wrap objects and attached components (e.g. body-fixed offset frames).
  std::vector<pugi::xml_node> wraps, components;
  auto collect = [&](pugi::xml_node body) {
    for (pugi::xml_node w : SetObjects(body.child("WrapObjectSet"))) wraps.push_back(w);
    for (pugi::xml_node k : Elements(body.child("components"))) components.push_back(k);
  };
  if (pugi::xml_node g = model_node_.child("Ground")) collect(g);
  for (pugi::xml_node b : SetObjects(model_node_.child("BodySet"))) collect(b);
  if (!wraps.empty())
    report_.ignored.push_back("WrapObjectSet (in bodies): " + CountKinds(wraps) + " ignored");
  if (!components.empty()) {
    report_.ignored.push_back("components (in bodies): " + CountKinds(components) + " ignored");
  }
}

OsimModel Importer::Run() {
  pugi::xml_node root = doc_.document_element();
  if (std::strcmp(root.name(), "OpenSimDocument") == 0) {
    if (pugi::xml_attribute v = root.attribute("Version")) {
      const std::string_view text = osim_xml::Trim(v.value());
      int version = 0;
      const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), version);
      if (text.empty() || ec != std::errc() || end != text.data() + text.size() || version < 0) {
        Fail(root, "Version must be a non-negative integer");
      }
      report_.document_version = version;
    }
    model_node_ = root.child("Model");
  } else if (std::strcmp(root.name(), "Model") == 0) {
    model_node_ = root;
  }
  if (!model_node_) Fail(root, "no <Model> element (not an OpenSim model file)");
  if (pugi::xml_node u = model_node_.child("length_units")) {
    const std::string_view t = Text(u);
    if (!t.empty() && t != "meters" && t != "meter" && t != "m") {
      Fail(u, "length_units '" + std::string(t) + "' not supported (only meters)");
    }
  }
  format40_ = static_cast<bool>(model_node_.child("JointSet"));
  if (pugi::xml_node g = model_node_.child("Ground")) {
    const char* n = g.attribute("name").value();
    if (*n) ground_name_ = n;
  }
  ReadBodies();
  if (format40_) {
    for (const BodyRecord& b : bodies_) {
      if (pugi::xml_node j = b.node.child("Joint"); j && !Elements(j).empty()) {
        Fail(j, "joint nested in a body in a model with a JointSet (mixed 2.x / 4.0 format)");
      }
    }
    ReadJoints40();
  } else {
    ReadJoints2x();
  }
  for (JointRecord& j : joints_) ReadCoordinates(&j);
  const std::vector<int> order = BuildOrder();

  OsimModel result;
  Model& model = result.model;
  model.name = model_node_.attribute("name").value();
  std::vector<int> joint_of(bodies_.size(), -1);
  for (std::size_t j = 0; j < joints_.size(); ++j) joint_of[joints_[j].child] = static_cast<int>(j);
  segment_of_.assign(bodies_.size(), -1);
  for (int b : order) {
    const JointRecord& jr = joints_[joint_of[b]];
    Segment seg;
    seg.name = bodies_[b].name;
    seg.mass_kg = bodies_[b].mass;
    seg.parent = jr.parent < 0 ? -1 : segment_of_[jr.parent];
    seg.joint.name = jr.name;
    seg.joint.type = jr.type;
    seg.joint.parent_offset = jr.parent_offset;
    seg.joint.child_offset = jr.child_offset;
    ReadAxes(jr, &seg.joint);
    segment_of_[b] = static_cast<int>(model.segments.size());
    model.segments.push_back(std::move(seg));
  }
  for (std::size_t c = 0; c < coordinates_.size(); ++c) {
    if (!coordinate_typed_[c]) {
      coordinates_[c].type = (used_by_translation_[c] && !used_by_rotation_[c])
                                 ? Coordinate::Type::kTranslational
                                 : Coordinate::Type::kRotational;
    }
  }
  model.coordinates = std::move(coordinates_);
  ReadMarkers(&model);
  ReportIgnored();
  model.Validate(source_);
  result.report = std::move(report_);
  return result;
}

}  // namespace

OsimModel ParseOsimModel(std::string_view xml, const std::string& source) {
  Importer importer(xml, source);
  return importer.Run();
}

OsimModel ReadOsimModel(const std::string& path) {
  return ParseOsimModel(ReadFileToString(path), path);
}

}  // namespace kt::skeleton
