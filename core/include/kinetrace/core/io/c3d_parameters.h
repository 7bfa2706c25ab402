// The parameter section of a C3D file: groups and typed parameters, kept in file order.
//
// A C3D parameter is an array of one element type (CHAR, BYTE, INT16 or FLOAT) with up to 7
// dimensions, stored column-major (the first dimension varies fastest). A CHAR array of dims
// [len, n] holds n strings of len characters each. kinetrace keeps the data bytes in host
// byte order with floats as IEEE-754 singles, whatever processor type the file was written
// for; the reader converts on the way in and the writer on the way out.
//
// Group and parameter names are case-insensitive (as every C3D reader treats them in
// practice); their spelling is kept as read.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

namespace kt {

// The C3D element type codes, as stored in the file.
enum class C3dType : std::int8_t { kChar = -1, kByte = 1, kInt16 = 2, kFloat = 4 };

// Bytes per element of `type`: 1, 1, 2, 4.
std::size_t C3dTypeSize(C3dType type);

// One parameter. Value type; cheap to copy for the small arrays C3D files hold.
class C3dParameter {
 public:
  C3dParameter() = default;
  // Raw constructor. `data` holds ElementCount(dims) elements of `type` in host byte order
  // (floats as IEEE singles). Throws kt::Error (kUsage) when the byte count does not match
  // the dimensions, when a dimension exceeds 255, or when there are more than 7 dimensions.
  C3dParameter(std::string group, std::string name, C3dType type, std::vector<int> dims,
               std::vector<std::uint8_t> data, std::string description = {}, bool locked = false);

  // Factories. A single value is stored with no dimensions (a C3D scalar); a vector with one
  // dimension [n]. Throw kt::Error (kUsage) when the array does not fit the format (more than
  // 255 elements per dimension, strings longer than 255 characters).
  static C3dParameter Int16(std::string group, std::string name, std::int16_t value);
  static C3dParameter Int16s(std::string group, std::string name,
                             const std::vector<std::int16_t>& values);
  static C3dParameter Float(std::string group, std::string name, float value);
  static C3dParameter Floats(std::string group, std::string name, const std::vector<float>& values);
  // A float array with explicit dims (column-major), e.g. EVENT:TIMES [2, n].
  static C3dParameter FloatArray(std::string group, std::string name, std::vector<int> dims,
                                 const std::vector<float>& values);
  // A single string: CHAR [len] (an empty string gives CHAR [0]).
  static C3dParameter String(std::string group, std::string name, std::string_view value);
  // n strings padded with blanks to the longest one: CHAR [len, n]. `min_length` pads further
  // (C3D labels are conventionally at least 4 characters wide, descriptions 32 is common).
  static C3dParameter Strings(std::string group, std::string name,
                              const std::vector<std::string>& values, int min_length = 1);

  const std::string& group() const { return group_; }
  const std::string& name() const { return name_; }
  const std::string& description() const { return description_; }
  bool locked() const { return locked_; }
  C3dType type() const { return type_; }
  // Dimensions as stored (empty = scalar).
  const std::vector<int>& dims() const { return dims_; }
  // Raw element bytes, host byte order.
  const std::vector<std::uint8_t>& data() const { return data_; }
  // Number of elements: the product of dims (1 for a scalar).
  std::size_t element_count() const;

  void set_description(std::string description) { description_ = std::move(description); }
  void set_locked(bool locked) { locked_ = locked; }
  void set_group(std::string group) { group_ = std::move(group); }

  // Typed access. Numeric accessors accept BYTE (unsigned 0..255), INT16 (signed) and FLOAT;
  // they throw kt::Error (kBadInput) for CHAR parameters. Integers from FLOAT data are
  // rounded to nearest.
  std::vector<int> AsInts() const;
  // INT16 data read as unsigned 0..65535 (C3D counts above 32767 such as POINT:FRAMES);
  // BYTE and FLOAT as for AsInts.
  std::vector<int> AsUint16s() const;
  std::vector<double> AsDoubles() const;
  // First element (throws kt::Error (kBadInput) when the parameter is empty or CHAR).
  int AsInt() const;
  double AsDouble() const;
  // CHAR data as strings: dims [len] or scalar → one string; [len, n, m, ...] → n·m·...
  // strings of len characters. Trailing blanks and NULs are trimmed. Throws kt::Error
  // (kBadInput) for numeric parameters.
  std::vector<std::string> AsStrings() const;
  // The first string of AsStrings() ("" when there is none).
  std::string AsString() const;

 private:
  std::string group_;
  std::string name_;
  std::string description_;
  bool locked_ = false;
  C3dType type_ = C3dType::kInt16;
  std::vector<int> dims_;
  std::vector<std::uint8_t> data_;
};

// One parameter group.
struct C3dGroup {
  std::string name;
  std::string description;
  bool locked = false;
};

// Every group and parameter of a file, in file order, with case-insensitive lookup.
class C3dParameters {
 public:
  // The group with this name (case-insensitive), or nullptr.
  const C3dGroup* FindGroup(std::string_view group) const;
  // Adds the group when absent (appended at the end) and returns it. When the group exists
  // its description and lock flag are left as they are.
  C3dGroup& AddGroup(std::string_view group, std::string_view description = {},
                     bool locked = false);

  // The parameter group:name (case-insensitive), or nullptr.
  const C3dParameter* Find(std::string_view group, std::string_view name) const;
  // Adds the parameter (creating its group when needed) or replaces the one with the same
  // group and name in place (keeping its position).
  void Set(C3dParameter parameter);
  // Removes group:name; returns whether it existed.
  bool Remove(std::string_view group, std::string_view name);
  // Removes the group and all its parameters; returns whether the group or any of its
  // parameters existed.
  bool RemoveGroup(std::string_view group);

  // Groups in file order (a group first referenced by a parameter comes where it was first
  // seen).
  const std::vector<C3dGroup>& groups() const { return groups_; }
  // Parameters in file order.
  const std::vector<C3dParameter>& parameters() const { return parameters_; }
  bool empty() const { return parameters_.empty() && groups_.empty(); }

 private:
  static std::string Key(std::string_view group, std::string_view name);
  void Reindex();

  std::vector<C3dGroup> groups_;
  std::vector<C3dParameter> parameters_;
  std::unordered_map<std::string, std::size_t> index_;  // upper-case "GROUP:NAME" → position
};

}  // namespace kt
