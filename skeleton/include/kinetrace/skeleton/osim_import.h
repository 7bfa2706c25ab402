// Import of OpenSim models (.osim XML) into a kinetrace Model, and of the IK setup XML.
//
// Both the 4.0 format (JointSet with PhysicalOffsetFrames, Version ≥ 30500) and the 2.x/3.x
// format (joints nested in bodies, Version 20303 / 30000) are read: Body, CustomJoint
// (SpatialTransform), PinJoint, WeldJoint, UniversalJoint, BallJoint, FreeJoint, CoordinateSet,
// MarkerSet, and the functions Constant, LinearFunction, PolynomialFunction, NaturalCubicSpline,
// SimmSpline and MultiplierFunction (../shared/docs/formats.md). Elements kinetrace does not
// model (muscles and other forces, wrap objects, constraints, contact geometry, probes,
// controllers) are listed in the report and ignored; a joint or function kinetrace cannot
// represent exactly is an error, never silently approximated.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "kinetrace/skeleton/model.h"

namespace kt::skeleton {

struct OsimImportReport {
  int document_version = 0;  // OpenSimDocument Version attribute, e.g. 20303 or 40000
  // One line per ignored element kind, e.g. "ForceSet: 54 Thelen2003Muscle ignored".
  std::vector<std::string> ignored;
};

struct OsimModel {
  Model model;  // validated; lengths in metres, angles in radians
  OsimImportReport report;
};

// Parses .osim XML text; `source` names the file in errors. Throws kt::Error (kBadInput) with
// the file and the XML element path on malformed or unsupported content.
OsimModel ParseOsimModel(std::string_view xml, const std::string& source);
// Reads and parses the file at `path` (kIo if unreadable).
OsimModel ReadOsimModel(const std::string& path);

}  // namespace kt::skeleton
