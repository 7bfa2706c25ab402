#include "kinetrace/skeleton/ik_setup.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <pugixml.hpp>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "osim_xml.h"

namespace kt::skeleton {
namespace {

using osim_xml::Fail;
using osim_xml::Text;

// `text` (trimmed) relative to the folder of `source`; empty stays empty, absolute stays as is.
std::string Resolve(std::string_view text, const std::string& source) {
  const std::string_view t = osim_xml::Trim(text);
  if (t.empty()) return {};
  const std::filesystem::path p{std::string(t)};
  if (p.is_absolute()) return p.lexically_normal().string();
  return (std::filesystem::path(source).parent_path() / p).lexically_normal().string();
}

double NonNegative(const std::string& source, pugi::xml_node n) {
  const double v = osim_xml::FiniteNumber(source, n);
  if (v < 0.0) Fail(source, n, "must not be negative");
  return v;
}

template <typename Task>
void AddOrReplace(std::vector<Task>* tasks, Task task) {
  for (Task& t : *tasks) {
    if (t.name == task.name) {
      t = std::move(task);
      return;
    }
  }
  tasks->push_back(std::move(task));
}

// Reads the tasks of an <IKTaskSet> element (its <objects>) into `setup`.
void ReadTasks(pugi::xml_node set, const std::string& source, IkSetup* setup) {
  for (pugi::xml_node t = set.child("objects").first_child(); t; t = t.next_sibling()) {
    if (t.type() != pugi::node_element) continue;
    const std::string kind = t.name();
    const std::string name = t.attribute("name").value();
    if (kind != "IKMarkerTask" && kind != "IKCoordinateTask") {
      Fail(source, t, "unknown task type <" + kind + ">");
    }
    if (name.empty()) Fail(source, t, "task without a name");
    const pugi::xml_node apply = t.child("apply");
    const pugi::xml_node weight = t.child("weight");
    if (kind == "IKMarkerTask") {
      IkMarkerTask task;
      task.name = name;
      if (apply) task.apply = osim_xml::Bool(source, apply);
      if (weight) task.weight = NonNegative(source, weight);
      AddOrReplace(&setup->marker_tasks, std::move(task));
      continue;
    }
    IkCoordinateTask task;
    task.name = name;
    if (apply) task.apply = osim_xml::Bool(source, apply);
    if (weight) task.weight = NonNegative(source, weight);
    if (pugi::xml_node vt = t.child("value_type")) {
      const std::string_view v = Text(vt);
      if (v == "default_value") {
        task.value_type = IkCoordinateTask::ValueType::kDefaultValue;
      } else if (v == "manual_value") {
        task.value_type = IkCoordinateTask::ValueType::kManualValue;
      } else if (v == "from_file") {
        task.value_type = IkCoordinateTask::ValueType::kFromFile;
      } else {
        Fail(source, vt,
             "value_type must be default_value, manual_value or from_file, not '" + std::string(v) +
                 "'");
      }
    }
    if (pugi::xml_node val = t.child("value")) task.value = osim_xml::FiniteNumber(source, val);
    AddOrReplace(&setup->coordinate_tasks, std::move(task));
  }
}

}  // namespace

void ParseIkTaskSet(std::string_view xml, const std::string& source, IkSetup* setup) {
  pugi::xml_document doc;
  osim_xml::LoadXml(xml, source, &doc);
  pugi::xml_node root = doc.document_element();
  pugi::xml_node set = std::strcmp(root.name(), "IKTaskSet") == 0 ? root : root.child("IKTaskSet");
  if (!set) Fail(source, root, "no <IKTaskSet> element");
  ReadTasks(set, source, setup);
}

IkSetup ParseIkSetup(std::string_view xml, const std::string& source) {
  pugi::xml_document doc;
  osim_xml::LoadXml(xml, source, &doc);
  pugi::xml_node root = doc.document_element();
  pugi::xml_node tool;
  for (const char* name : {"InverseKinematicsTool", "InverseKinemtaticsTool"}) {
    if (std::strcmp(root.name(), name) == 0) tool = root;
    if (!tool) tool = root.child(name);
  }
  if (!tool) Fail(source, root, "no <InverseKinematicsTool> element");

  IkSetup setup;
  setup.name = tool.attribute("name").value();
  setup.model_file = Resolve(Text(tool.child("model_file")), source);
  setup.marker_file = Resolve(Text(tool.child("marker_file")), source);
  setup.coordinate_file = Resolve(Text(tool.child("coordinate_file")), source);
  setup.output_motion_file = Resolve(Text(tool.child("output_motion_file")), source);
  if (pugi::xml_node a = tool.child("accuracy")) {
    setup.accuracy = osim_xml::FiniteNumber(source, a);
    if (!(setup.accuracy > 0.0)) Fail(source, a, "accuracy must be positive");
  }
  if (pugi::xml_node w = tool.child("constraint_weight")) {
    // OpenSim allows "Infinity" (constraints strictly enforced).
    const std::vector<double> v = osim_xml::Numbers(source, w);
    if (v.size() != 1 || std::isnan(v[0]) || v[0] < 0.0) {
      Fail(source, w, "constraint_weight must be one non-negative number or Infinity");
    }
    setup.constraint_weight = v[0];
  }
  if (pugi::xml_node tr = tool.child("time_range")) {
    const std::vector<double> v = osim_xml::FiniteNumbers(source, tr, 2);
    if (v[0] > v[1]) Fail(source, tr, "time_range start is after its end");
    setup.time_range = std::make_pair(v[0], v[1]);
  }
  for (pugi::xml_node set = tool.child("IKTaskSet"); set; set = set.next_sibling("IKTaskSet")) {
    const std::string_view file = osim_xml::Trim(set.attribute("file").value());
    if (!file.empty()) {
      const std::string path = Resolve(file, source);
      ParseIkTaskSet(ReadFileToString(path), path, &setup);
    }
    ReadTasks(set, source, &setup);
  }
  return setup;
}

IkSetup ReadIkSetup(const std::string& path) { return ParseIkSetup(ReadFileToString(path), path); }

}  // namespace kt::skeleton
