#include "kinetrace/core/io/c3d_parameters.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <utility>

#include "kinetrace/core/error.h"

namespace kt {

namespace {

constexpr int kMaxDims = 7;
constexpr int kMaxDim = 255;

std::size_t Product(const std::vector<int>& dims) {
  std::size_t n = 1;
  for (int d : dims) n *= static_cast<std::size_t>(d);
  return n;
}

std::string Trimmed(std::string_view s) {
  std::size_t end = s.size();
  while (end > 0 && (s[end - 1] == ' ' || s[end - 1] == '\0')) --end;
  return std::string(s.substr(0, end));
}

std::vector<std::uint8_t> BytesOf(const void* data, std::size_t n) {
  const auto* p = static_cast<const std::uint8_t*>(data);
  return std::vector<std::uint8_t>(p, p + n);
}

}  // namespace

std::size_t C3dTypeSize(C3dType type) {
  switch (type) {
    case C3dType::kChar:
    case C3dType::kByte:
      return 1;
    case C3dType::kInt16:
      return 2;
    case C3dType::kFloat:
      return 4;
  }
  return 1;
}

C3dParameter::C3dParameter(std::string group, std::string name, C3dType type, std::vector<int> dims,
                           std::vector<std::uint8_t> data, std::string description, bool locked)
    : group_(std::move(group)),
      name_(std::move(name)),
      description_(std::move(description)),
      locked_(locked),
      type_(type),
      dims_(std::move(dims)),
      data_(std::move(data)) {
  const std::string where = group_ + ":" + name_;
  if (dims_.size() > static_cast<std::size_t>(kMaxDims)) {
    throw Error::Usage("C3D parameter " + where + " has more than 7 dimensions");
  }
  for (int d : dims_) {
    if (d < 0 || d > kMaxDim) {
      throw Error::Usage("C3D parameter " + where + " has dimension " + std::to_string(d) +
                         " (must be 0..255)");
    }
  }
  if (data_.size() != Product(dims_) * C3dTypeSize(type_)) {
    throw Error::Usage("C3D parameter " + where + " has " + std::to_string(data_.size()) +
                       " data bytes, its dimensions need " +
                       std::to_string(Product(dims_) * C3dTypeSize(type_)));
  }
}

C3dParameter C3dParameter::Int16(std::string group, std::string name, std::int16_t value) {
  return C3dParameter(std::move(group), std::move(name), C3dType::kInt16, {},
                      BytesOf(&value, sizeof value));
}

C3dParameter C3dParameter::Int16s(std::string group, std::string name,
                                  const std::vector<std::int16_t>& values) {
  return C3dParameter(std::move(group), std::move(name), C3dType::kInt16,
                      {static_cast<int>(values.size())},
                      BytesOf(values.data(), values.size() * sizeof(std::int16_t)));
}

C3dParameter C3dParameter::Float(std::string group, std::string name, float value) {
  return C3dParameter(std::move(group), std::move(name), C3dType::kFloat, {},
                      BytesOf(&value, sizeof value));
}

C3dParameter C3dParameter::Floats(std::string group, std::string name,
                                  const std::vector<float>& values) {
  return FloatArray(std::move(group), std::move(name), {static_cast<int>(values.size())}, values);
}

C3dParameter C3dParameter::FloatArray(std::string group, std::string name, std::vector<int> dims,
                                      const std::vector<float>& values) {
  return C3dParameter(std::move(group), std::move(name), C3dType::kFloat, std::move(dims),
                      BytesOf(values.data(), values.size() * sizeof(float)));
}

C3dParameter C3dParameter::String(std::string group, std::string name, std::string_view value) {
  return C3dParameter(std::move(group), std::move(name), C3dType::kChar,
                      {static_cast<int>(value.size())}, BytesOf(value.data(), value.size()));
}

C3dParameter C3dParameter::Strings(std::string group, std::string name,
                                   const std::vector<std::string>& values, int min_length) {
  std::size_t len = static_cast<std::size_t>(std::max(min_length, 0));
  for (const std::string& v : values) len = std::max(len, v.size());
  std::vector<std::uint8_t> data(len * values.size(), static_cast<std::uint8_t>(' '));
  for (std::size_t i = 0; i < values.size(); ++i) {
    std::memcpy(data.data() + i * len, values[i].data(), values[i].size());
  }
  return C3dParameter(std::move(group), std::move(name), C3dType::kChar,
                      {static_cast<int>(len), static_cast<int>(values.size())}, std::move(data));
}

std::size_t C3dParameter::element_count() const { return Product(dims_); }

std::vector<int> C3dParameter::AsInts() const {
  const std::size_t n = data_.size() / C3dTypeSize(type_);
  std::vector<int> out(n);
  switch (type_) {
    case C3dType::kChar:
      throw Error::BadInput(
          {}, "C3D parameter " + group_ + ":" + name_ + " holds characters, not numbers");
    case C3dType::kByte:
      for (std::size_t i = 0; i < n; ++i) out[i] = data_[i];
      break;
    case C3dType::kInt16:
      for (std::size_t i = 0; i < n; ++i) {
        std::int16_t v;
        std::memcpy(&v, data_.data() + 2 * i, 2);
        out[i] = v;
      }
      break;
    case C3dType::kFloat:
      for (std::size_t i = 0; i < n; ++i) {
        float v;
        std::memcpy(&v, data_.data() + 4 * i, 4);
        // Clamp before converting: a float outside int range is undefined behaviour to cast.
        const double d =
            std::isfinite(v) ? std::clamp<double>(std::round(v), -2147483647.0, 2147483647.0) : 0.0;
        out[i] = static_cast<int>(d);
      }
      break;
  }
  return out;
}

std::vector<int> C3dParameter::AsUint16s() const {
  std::vector<int> out = AsInts();
  if (type_ == C3dType::kInt16) {
    for (int& v : out) v &= 0xFFFF;
  }
  return out;
}

std::vector<double> C3dParameter::AsDoubles() const {
  if (type_ == C3dType::kFloat) {
    const std::size_t n = data_.size() / 4;
    std::vector<double> out(n);
    for (std::size_t i = 0; i < n; ++i) {
      float v;
      std::memcpy(&v, data_.data() + 4 * i, 4);
      out[i] = v;
    }
    return out;
  }
  const std::vector<int> ints = AsInts();
  return std::vector<double>(ints.begin(), ints.end());
}

int C3dParameter::AsInt() const {
  const std::vector<int> v = AsInts();
  if (v.empty()) throw Error::BadInput({}, "C3D parameter " + group_ + ":" + name_ + " is empty");
  return v.front();
}

double C3dParameter::AsDouble() const {
  const std::vector<double> v = AsDoubles();
  if (v.empty()) throw Error::BadInput({}, "C3D parameter " + group_ + ":" + name_ + " is empty");
  return v.front();
}

std::vector<std::string> C3dParameter::AsStrings() const {
  if (type_ != C3dType::kChar) {
    throw Error::BadInput({}, "C3D parameter " + group_ + ":" + name_ + " is numeric, not text");
  }
  const std::string_view all(reinterpret_cast<const char*>(data_.data()), data_.size());
  if (dims_.size() <= 1) return {Trimmed(all)};
  const std::size_t len = static_cast<std::size_t>(dims_[0]);
  const std::size_t n = len == 0 ? Product({dims_.begin() + 1, dims_.end()}) : all.size() / len;
  std::vector<std::string> out;
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i)
    out.push_back(len == 0 ? "" : Trimmed(all.substr(i * len, len)));
  return out;
}

std::string C3dParameter::AsString() const {
  std::vector<std::string> s = AsStrings();
  return s.empty() ? std::string() : std::move(s.front());
}

std::string C3dParameters::Key(std::string_view group, std::string_view name) {
  std::string key;
  key.reserve(group.size() + name.size() + 1);
  for (char c : group)
    key.push_back(static_cast<char>(std::toupper(static_cast<unsigned char>(c))));
  key.push_back(':');
  for (char c : name) key.push_back(static_cast<char>(std::toupper(static_cast<unsigned char>(c))));
  return key;
}

const C3dGroup* C3dParameters::FindGroup(std::string_view group) const {
  const std::string key = Key(group, {});
  for (const C3dGroup& g : groups_) {
    if (Key(g.name, {}) == key) return &g;
  }
  return nullptr;
}

C3dGroup& C3dParameters::AddGroup(std::string_view group, std::string_view description,
                                  bool locked) {
  const std::string key = Key(group, {});
  for (C3dGroup& g : groups_) {
    if (Key(g.name, {}) == key) return g;
  }
  groups_.push_back(C3dGroup{std::string(group), std::string(description), locked});
  return groups_.back();
}

const C3dParameter* C3dParameters::Find(std::string_view group, std::string_view name) const {
  const auto it = index_.find(Key(group, name));
  return it == index_.end() ? nullptr : &parameters_[it->second];
}

void C3dParameters::Set(C3dParameter parameter) {
  AddGroup(parameter.group());
  std::string key = Key(parameter.group(), parameter.name());
  const auto it = index_.find(key);
  if (it != index_.end()) {
    parameters_[it->second] = std::move(parameter);
    return;
  }
  index_.emplace(std::move(key), parameters_.size());
  parameters_.push_back(std::move(parameter));
}

bool C3dParameters::Remove(std::string_view group, std::string_view name) {
  const auto it = index_.find(Key(group, name));
  if (it == index_.end()) return false;
  parameters_.erase(parameters_.begin() + static_cast<std::ptrdiff_t>(it->second));
  Reindex();
  return true;
}

bool C3dParameters::RemoveGroup(std::string_view group) {
  const std::string key = Key(group, {});
  const auto before_groups = groups_.size();
  const auto before_parameters = parameters_.size();
  groups_.erase(std::remove_if(groups_.begin(), groups_.end(),
                               [&](const C3dGroup& g) { return Key(g.name, {}) == key; }),
                groups_.end());
  parameters_.erase(
      std::remove_if(parameters_.begin(), parameters_.end(),
                     [&](const C3dParameter& p) { return Key(p.group(), {}) == key; }),
      parameters_.end());
  Reindex();
  return groups_.size() != before_groups || parameters_.size() != before_parameters;
}

void C3dParameters::Reindex() {
  index_.clear();
  for (std::size_t i = 0; i < parameters_.size(); ++i) {
    index_.emplace(Key(parameters_[i].group(), parameters_[i].name()), i);
  }
}

}  // namespace kt
