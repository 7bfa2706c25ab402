// C3D reader. Every read is bounds-checked against the buffer; every size taken from the
// file is checked against what the file could hold before anything is allocated.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <map>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include "c3d_codec.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/file_util.h"
#include "text_parse.h"

namespace kt {

std::string_view ToString(C3dProcessor processor) {
  switch (processor) {
    case C3dProcessor::kIntel:
      return "Intel";
    case C3dProcessor::kDec:
      return "DEC";
    case C3dProcessor::kMips:
      return "MIPS";
  }
  return "Intel";
}

std::string_view ToString(C3dStorage storage) {
  return storage == C3dStorage::kInt16 ? "int16" : "float";
}

double C3dRotations::valid_fraction() const {
  if (reliability.empty()) return 0.0;
  const auto valid =
      std::count_if(reliability.begin(), reliability.end(), [](double r) { return r >= 0.0; });
  return static_cast<double>(valid) / static_cast<double>(reliability.size());
}

void RotateRotations(const Eigen::Matrix3d& R, C3dRotations* rotations) {
  Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
  t.topLeftCorner<3, 3>() = R;
  for (std::size_t i = 0; i < rotations->poses.size(); ++i) {
    if (rotations->reliability[i] >= 0.0) rotations->poses[i] = t * rotations->poses[i];
  }
}

namespace {

using c3d_internal::Codec;

constexpr std::size_t kBlock = 512;
constexpr int kHeaderEventKey = 12345;
constexpr int kMaxHeaderEvents = 18;

class C3dReader {
 public:
  C3dReader(std::string_view bytes, const std::string& file)
      : b_(reinterpret_cast<const std::uint8_t*>(bytes.data())), size_(bytes.size()), file_(file) {}

  C3dFile Read();

 private:
  // A group record of the parameter section.
  struct GroupRecord {
    std::string name;
    std::string description;
    bool locked;
  };
  // A parameter record: its group id, its file offset and the parameter (group not yet set).
  struct ParamRecord {
    int group_id;
    std::size_t offset;
    C3dParameter parameter;
  };
  // The analog channel layout: channels, samples per point frame, values per point frame.
  struct AnalogLayout {
    int channels = 0;
    std::int64_t samples_per_frame = 0;
    std::int64_t values_per_frame = 0;
  };
  // Per channel: value = (raw − offset) · gain; raw values unsigned (ANALOG:FORMAT UNSIGNED).
  struct AnalogScaling {
    std::vector<double> offset, gain;
    bool is_unsigned = false;
  };
  // The rotation section: rotations, samples per point frame, byte offset of its first sample
  // and the byte offset reported for errors in its size (the DATA_START record).
  struct RotationLayout {
    int used = 0;
    std::int64_t ratio = 1;
    std::size_t data_pos = 0;
    std::size_t data_start_at = 0;
  };
  // The data section's layout as the sample decoder needs it.
  struct SampleLayout {
    std::size_t frames = 0, points = 0, channels = 0, samples_per_frame = 0;
    std::size_t esize = 4;  // bytes per value: 4 (float) or 2 (int16)
    bool is_float = true;
    double scale = 1.0;       // POINT:SCALE (signed)
    double m_per_unit = 1.0;  // metres per point unit
  };

  [[noreturn]] void Fail(std::size_t offset, const std::string& message) const {
    throw Error::BadInputAtByte(file_, static_cast<std::int64_t>(offset), message);
  }
  // Requires bytes [offset, offset + n) to exist.
  void Need(std::size_t offset, std::size_t n, const char* what) const {
    if (offset > size_ || n > size_ - offset) {
      Fail(std::min(offset, size_), std::string("file ends inside ") + what + " (needs " +
                                        std::to_string(n) + " bytes at offset " +
                                        std::to_string(offset) + ", file has " +
                                        std::to_string(size_) + ")");
    }
  }
  // 1-based header word.
  std::uint16_t HeaderWord(int word) const { return codec_.U16(b_ + 2 * (word - 1)); }
  float HeaderFloat(int word) const { return codec_.F32(b_ + 2 * (word - 1)); }

  // The processor named by the parameter section header at byte `section` (throws for an
  // unknown one).
  C3dProcessor ReadProcessor(std::size_t section) const;
  void ReadParameters(std::size_t section, C3dParameters* out);
  // The type of the parameter record whose type byte is at q (throws for an unknown code).
  C3dType ReadParameterType(std::size_t q, const std::string& name) const;
  // The parameter record `name` whose type byte is at q: type, dimensions, data (host
  // format) and description; bounds-checked.
  C3dParameter ReadParameterBody(std::size_t q, std::string name, bool locked) const;
  // Adds the groups and parameters to `out` in file order (a parameter without a group
  // record under "GROUP<id>") and records their offsets.
  void StoreParameters(const std::vector<std::pair<int, std::size_t>>& order,
                       std::map<int, GroupRecord>& groups, std::vector<ParamRecord>& params,
                       C3dParameters* out);

  // Point count (POINT:USED, else header word 2; ≥ 0) and scale (POINT:SCALE, else header
  // words 7-8; finite, non-zero, negative = float storage): sets out's point_scale, storage
  // and max_interpolation_gap; returns the point count.
  int ReadPointLayout(C3dFile* out) const;
  // The byte offset of the first frame (DATA_START block from header word 9, else
  // POINT:DATA_START; ≥ 2, inside the file); sets out->data_start_block.
  std::size_t ReadDataStart(C3dFile* out) const;
  // The point frame rate (Hz, positive): POINT:RATE, else header words 11-12.
  double ReadRate() const;
  // The frame count (≥ 1; see ParseC3d for the sources); sets out->first_frame (≥ 1).
  std::int64_t ReadFrameCount(C3dFile* out) const;
  // The analog layout from ANALOG:USED, header words 3 and 10 and ANALOG:RATE / rate (Hz).
  AnalogLayout ReadAnalogLayout(double rate) const;
  // The rotation layout from ROTATION:USED (0 when absent), RATIO (else RATE / rate, else 1)
  // and DATA_START (required when USED > 0; ≥ 2, inside the file); rate in Hz.
  RotationLayout ReadRotationLayout(double rate) const;
  // Throws unless the rotation section starts at or after `point_data_end` (the end of the
  // point/analog frames) and `frames` frames of rotation samples fit before the end of the file.
  void CheckRotationData(const RotationLayout& layout, std::int64_t frames,
                         std::size_t point_data_end) const;
  // Decodes every rotation sample (translations times m_per_unit) into out; rate in Hz.
  void ReadRotations(const RotationLayout& layout, std::size_t frames, double rate,
                     double m_per_unit, C3dRotations* out) const;
  // Throws unless `frames` frames of `points` points and `analog_values` analog values of
  // esize bytes fit between data_pos and the end of the file.
  void CheckDataSize(std::int64_t frames, int points, std::int64_t analog_values, std::size_t esize,
                     std::size_t data_pos) const;
  // POINT:UNITS (millimetres when absent or empty; throws for an unknown unit).
  LengthUnit ReadUnit() const;
  // The scaling of nch channels from ANALOG:FORMAT, GEN_SCALE, SCALE and OFFSET.
  AnalogScaling ReadAnalogScaling(std::size_t nch) const;
  // Fills a's rate (Hz; ANALOG:RATE, else rate · samples per frame), labels, units and
  // descriptions of nch channels and sizes its samples to frames × samples per frame rows.
  void ReadAnalogDescription(std::size_t nch, double rate, std::int64_t spf, std::size_t frames,
                             AnalogChannels* a) const;
  // Decodes the W4 point record at p to its coordinates (file units) and W4 word (−1 for a
  // non-finite or out-of-range float W4); returns whether the coordinates are finite.
  bool DecodePoint(const std::uint8_t* p, bool is_float, double xyz[3], std::int64_t* w4) const;
  // Decodes every frame's points (m, residuals in m, camera masks) and analog values from
  // data_pos into data.
  void ReadSamples(std::size_t data_pos, const SampleLayout& layout, const AnalogScaling& scaling,
                   MarkerTrajectories* data) const;
  // The header event table (at most 18 events) into out->header_events.
  void ReadHeaderEvents(C3dFile* out) const;
  // Events of the EVENT group when it holds any, else the header events, into out->data.
  void ReadEvents(C3dFile* out) const;

  // Parameter accessors that name the file on failure.
  const C3dParameter* Param(std::string_view group, std::string_view name) const {
    return params_->Find(group, name);
  }
  int ParamInt(const C3dParameter& p) const;
  int ParamUint16(const C3dParameter& p) const;
  double ParamDouble(const C3dParameter& p) const;
  std::vector<std::string> ParamStrings(const C3dParameter& p) const;
  // GROUP:NAME, NAME2, NAME3, ... concatenated, as long as fewer than `wanted` strings.
  std::vector<std::string> StringList(std::string_view group, std::string_view name,
                                      std::size_t wanted) const;
  std::vector<double> NumberList(std::string_view group, std::string_view name) const;

  // File offset of the record of parameter `p` (0 if unknown).
  std::size_t At(const C3dParameter& p) const {
    const auto it = record_offsets_.find(Key(p.group(), p.name()));
    return it == record_offsets_.end() ? 0 : it->second;
  }
  static std::string Key(std::string_view group, std::string_view name) {
    std::string k;
    for (char c : group)
      k.push_back(static_cast<char>(std::toupper(static_cast<unsigned char>(c))));
    k.push_back(':');
    for (char c : name) k.push_back(static_cast<char>(std::toupper(static_cast<unsigned char>(c))));
    return k;
  }

  const std::uint8_t* b_;
  std::size_t size_;
  const std::string& file_;
  Codec codec_{C3dProcessor::kIntel};
  const C3dParameters* params_ = nullptr;
  std::unordered_map<std::string, std::size_t> record_offsets_;
};

// The accessors report a wrong type or an empty value at the parameter's record.
int C3dReader::ParamInt(const C3dParameter& p) const {
  try {
    return p.AsInt();
  } catch (const Error& e) {
    Fail(At(p), e.message());
  }
}

int C3dReader::ParamUint16(const C3dParameter& p) const {
  std::vector<int> v;
  try {
    v = p.AsUint16s();
  } catch (const Error& e) {
    Fail(At(p), e.message());
  }
  if (v.empty()) Fail(At(p), "C3D parameter " + p.group() + ":" + p.name() + " is empty");
  return v.front();
}

double C3dReader::ParamDouble(const C3dParameter& p) const {
  try {
    return p.AsDouble();
  } catch (const Error& e) {
    Fail(At(p), e.message());
  }
}

std::vector<std::string> C3dReader::ParamStrings(const C3dParameter& p) const {
  try {
    return p.AsStrings();
  } catch (const Error& e) {
    Fail(At(p), e.message());
  }
}

std::vector<std::string> C3dReader::StringList(std::string_view group, std::string_view name,
                                               std::size_t wanted) const {
  std::vector<std::string> out;
  for (int k = 1; out.size() < wanted; ++k) {
    const std::string n = k == 1 ? std::string(name) : std::string(name) + std::to_string(k);
    const C3dParameter* p = Param(group, n);
    if (!p) break;
    for (std::string& s : ParamStrings(*p)) out.push_back(std::move(s));
  }
  if (out.size() > wanted) out.resize(wanted);
  return out;
}

std::vector<double> C3dReader::NumberList(std::string_view group, std::string_view name) const {
  const C3dParameter* p = Param(group, name);
  if (!p) return {};
  try {
    return p->AsDoubles();
  } catch (const Error& e) {
    Fail(At(*p), e.message());
  }
}

void C3dReader::ReadParameters(std::size_t section, C3dParameters* out) {
  std::map<int, GroupRecord> groups;
  // Records in file order: group id (< 0) or index into `params` (>= 0).
  std::vector<std::pair<int, std::size_t>> order;
  std::vector<ParamRecord> params;

  std::size_t pos = section + 4;
  while (true) {
    if (pos + 2 > size_) Fail(pos, "file ends inside the parameter section");
    const auto nchar = static_cast<std::int8_t>(b_[pos]);
    const auto id = static_cast<std::int8_t>(b_[pos + 1]);
    if (nchar == 0 || id == 0) break;  // end of the parameter records
    const std::size_t name_len = static_cast<std::size_t>(nchar < 0 ? -nchar : nchar);
    Need(pos + 2, name_len + 2, "a parameter record name");
    std::string name(reinterpret_cast<const char*>(b_ + pos + 2), name_len);
    const std::size_t offset_pos = pos + 2 + name_len;
    const std::int16_t next_offset = codec_.I16(b_ + offset_pos);
    if (next_offset < 0) {
      Fail(offset_pos, "parameter record '" + name + "' points backwards (offset " +
                           std::to_string(next_offset) + ")");
    }
    std::size_t q = offset_pos + 2;
    if (id < 0) {
      Need(q, 1, "a group record");
      const std::size_t desc_len = b_[q];
      Need(q + 1, desc_len, "a group description");
      GroupRecord g{std::move(name),
                    std::string(reinterpret_cast<const char*>(b_ + q + 1), desc_len), nchar < 0};
      order.emplace_back(id, 0);
      groups[-id] = std::move(g);
    } else {
      order.emplace_back(id, params.size());
      params.push_back(ParamRecord{id, pos, ReadParameterBody(q, std::move(name), nchar < 0)});
    }
    if (next_offset == 0) break;  // last record
    const std::size_t next = offset_pos + static_cast<std::size_t>(next_offset);
    if (next >= size_) {
      Fail(offset_pos, "parameter record offset points outside the file (to byte " +
                           std::to_string(next) + ")");
    }
    pos = next;  // strictly forward: the loop ends
  }
  StoreParameters(order, groups, params, out);
}

C3dType C3dReader::ReadParameterType(std::size_t q, const std::string& name) const {
  const auto type_code = static_cast<std::int8_t>(b_[q]);
  switch (type_code) {
    case -1:
      return C3dType::kChar;
    case 1:
      return C3dType::kByte;
    case 2:
      return C3dType::kInt16;
    case 4:
      return C3dType::kFloat;
    default:
      Fail(q, "parameter '" + name + "' has unknown type code " + std::to_string(type_code));
  }
}

C3dParameter C3dReader::ReadParameterBody(std::size_t q, std::string name, bool locked) const {
  Need(q, 2, "a parameter record");
  const C3dType type = ReadParameterType(q, name);
  const std::size_t ndims = b_[q + 1];
  if (ndims > 7) {
    Fail(q + 1,
         "parameter '" + name + "' has " + std::to_string(ndims) + " dimensions (at most 7)");
  }
  Need(q + 2, ndims, "parameter dimensions");
  std::vector<int> dims(ndims);
  std::uint64_t count = 1;  // ≤ 255^7 · 4: no overflow in 64 bits
  for (std::size_t k = 0; k < ndims; ++k) {
    dims[k] = b_[q + 2 + k];
    count *= static_cast<std::uint64_t>(dims[k]);
  }
  const std::size_t esize = C3dTypeSize(type);
  const std::uint64_t nbytes = count * esize;
  const std::size_t data_pos = q + 2 + ndims;
  if (nbytes > size_ - std::min(data_pos, size_)) {
    Fail(data_pos, "parameter '" + name + "' needs " + std::to_string(nbytes) +
                       " data bytes, more than the file holds");
  }
  std::vector<std::uint8_t> data(static_cast<std::size_t>(nbytes));
  const std::uint8_t* src = b_ + data_pos;
  if (type == C3dType::kInt16) {
    for (std::size_t i = 0; i < count; ++i) {
      const std::int16_t v = codec_.I16(src + 2 * i);
      std::memcpy(data.data() + 2 * i, &v, 2);
    }
  } else if (type == C3dType::kFloat) {
    for (std::size_t i = 0; i < count; ++i) {
      const float v = codec_.F32(src + 4 * i);
      std::memcpy(data.data() + 4 * i, &v, 4);
    }
  } else if (nbytes > 0) {
    std::memcpy(data.data(), src, static_cast<std::size_t>(nbytes));
  }
  const std::size_t desc_pos = data_pos + static_cast<std::size_t>(nbytes);
  std::string description;
  // The description is optional in practice at the very end of the section.
  if (desc_pos < size_) {
    const std::size_t desc_len = b_[desc_pos];
    Need(desc_pos + 1, desc_len, "a parameter description");
    description.assign(reinterpret_cast<const char*>(b_ + desc_pos + 1), desc_len);
  }
  return C3dParameter({}, std::move(name), type, std::move(dims), std::move(data),
                      std::move(description), locked);
}

void C3dReader::StoreParameters(const std::vector<std::pair<int, std::size_t>>& order,
                                std::map<int, GroupRecord>& groups,
                                std::vector<ParamRecord>& params, C3dParameters* out) {
  for (const auto& [id, index] : order) {
    if (id < 0) {
      const GroupRecord& g = groups[-id];
      C3dGroup& group = out->AddGroup(g.name);
      group.description = g.description;
      group.locked = g.locked;
      continue;
    }
    ParamRecord& r = params[index];
    const auto it = groups.find(r.group_id);
    // A parameter whose group record is missing is kept under a synthetic group name.
    r.parameter.set_group(it != groups.end() ? it->second.name
                                             : "GROUP" + std::to_string(r.group_id));
    record_offsets_[Key(r.parameter.group(), r.parameter.name())] = r.offset;
    out->Set(std::move(r.parameter));
  }
}

C3dProcessor C3dReader::ReadProcessor(std::size_t section) const {
  const int processor_code = static_cast<int>(b_[section + 3]) - 83;
  switch (processor_code) {
    case 1:
      return C3dProcessor::kIntel;
    case 2:
      return C3dProcessor::kDec;
    case 3:
      return C3dProcessor::kMips;
    default:
      Fail(section + 3, "unknown C3D processor type " + std::to_string(b_[section + 3]) +
                            " (expected 84, 85 or 86)");
  }
}

int C3dReader::ReadPointLayout(C3dFile* out) const {
  int points = HeaderWord(2);
  if (const C3dParameter* p = Param("POINT", "USED")) {
    points = ParamInt(*p);
    if (points < 0) Fail(At(*p), "POINT:USED is negative (" + std::to_string(points) + ")");
  }
  double scale = HeaderFloat(7);
  std::size_t scale_at = 12;
  if (const C3dParameter* p = Param("POINT", "SCALE")) {
    scale = ParamDouble(*p);
    scale_at = At(*p);
  }
  if (!std::isfinite(scale) || scale == 0.0) {
    Fail(scale_at, "POINT:SCALE is " + FormatNumber(scale) + " (must be finite and non-zero)");
  }
  out->point_scale = scale;
  out->storage = scale < 0 ? C3dStorage::kFloat : C3dStorage::kInt16;
  out->max_interpolation_gap = HeaderWord(6);
  return points;
}

std::size_t C3dReader::ReadDataStart(C3dFile* out) const {
  int data_start = HeaderWord(9);
  if (data_start == 0) {
    if (const C3dParameter* p = Param("POINT", "DATA_START")) data_start = ParamUint16(*p);
  }
  if (data_start < 2) Fail(16, "DATA_START block is " + std::to_string(data_start));
  const std::size_t data_pos = static_cast<std::size_t>(data_start - 1) * kBlock;
  if (data_pos > size_) {
    Fail(16, "DATA_START block " + std::to_string(data_start) + " is beyond the end of the file");
  }
  out->data_start_block = data_start;
  return data_pos;
}

double C3dReader::ReadRate() const {
  double rate = HeaderFloat(11);
  std::size_t rate_at = 20;
  if (const C3dParameter* p = Param("POINT", "RATE")) {
    rate = ParamDouble(*p);
    rate_at = At(*p);
  }
  if (!std::isfinite(rate) || rate <= 0.0) {
    Fail(rate_at, "frame rate is " + FormatNumber(rate) + " (must be finite and > 0)");
  }
  return rate;
}

std::int64_t C3dReader::ReadFrameCount(C3dFile* out) const {
  // POINT:FRAMES (65535 = see LONG_FRAMES / TRIAL), else the header range.
  const int header_first = HeaderWord(4);
  const int header_last = HeaderWord(5);
  std::int64_t trial_start = -1;
  std::int64_t trial_end = -1;
  {
    const C3dParameter* s = Param("TRIAL", "ACTUAL_START_FIELD");
    const C3dParameter* e = Param("TRIAL", "ACTUAL_END_FIELD");
    if (s && e && s->type() != C3dType::kChar && e->type() != C3dType::kChar) {
      const std::vector<int> sv = s->AsUint16s();
      const std::vector<int> ev = e->AsUint16s();
      if (sv.size() >= 2 && ev.size() >= 2) {
        trial_start = static_cast<std::int64_t>(sv[0]) | static_cast<std::int64_t>(sv[1]) << 16;
        trial_end = static_cast<std::int64_t>(ev[0]) | static_cast<std::int64_t>(ev[1]) << 16;
      }
    }
  }
  const bool trial_valid = trial_start >= 1 && trial_end >= trial_start;
  std::int64_t frames = -1;
  std::size_t frames_at = 8;  // header word 5
  if (const C3dParameter* p = Param("POINT", "FRAMES")) {
    frames_at = At(*p);
    frames =
        p->type() == C3dType::kFloat ? static_cast<std::int64_t>(ParamInt(*p)) : ParamUint16(*p);
    if (frames >= 65535) {
      if (const C3dParameter* lf = Param("POINT", "LONG_FRAMES")) {
        const double v = ParamDouble(*lf);
        frames_at = At(*lf);
        if (!std::isfinite(v) || v < 0 || v > 4294967295.0) {
          Fail(frames_at, "POINT:LONG_FRAMES is " + FormatNumber(v) +
                              " (must be a whole number from 0 to 4294967295)");
        }
        frames = static_cast<std::int64_t>(std::llround(v));
      } else if (trial_valid) {
        frames = trial_end - trial_start + 1;
      }
    }
  } else if (trial_valid) {
    frames = trial_end - trial_start + 1;
  } else if (header_last >= header_first) {
    frames = header_last - header_first + 1;
  }
  if (frames <= 0) {
    Fail(frames_at, "the file has no frames (frame count " + std::to_string(frames) + ")");
  }
  out->first_frame =
      trial_valid
          ? static_cast<int>(std::min<std::int64_t>(trial_start, std::numeric_limits<int>::max()))
          : header_first;
  if (out->first_frame < 1) out->first_frame = 1;
  return frames;
}

C3dReader::AnalogLayout C3dReader::ReadAnalogLayout(double rate) const {
  std::int64_t analog_per_frame = HeaderWord(3);
  int channels = 0;
  if (const C3dParameter* p = Param("ANALOG", "USED")) {
    channels = ParamInt(*p);
    if (channels < 0) Fail(At(*p), "ANALOG:USED is negative (" + std::to_string(channels) + ")");
  } else if (analog_per_frame > 0) {
    const std::int64_t spf = HeaderWord(10);
    if (spf <= 0 || analog_per_frame % spf != 0) {
      Fail(4, "analog values per frame (" + std::to_string(analog_per_frame) +
                  ") do not match the samples per frame (" + std::to_string(spf) + ")");
    }
    channels = static_cast<int>(analog_per_frame / spf);
  }
  std::int64_t spf = 0;
  if (channels > 0) {
    if (analog_per_frame == 0) {
      const std::vector<double> ar = NumberList("ANALOG", "RATE");
      const double r = ar.empty() ? 0.0 : ar.front() / rate;
      if (!std::isfinite(r) || r < 0.5 || r > 65535.0) {
        Fail(4, "cannot tell the analog samples per frame (header word 3 is 0)");
      }
      spf = std::llround(r);
      analog_per_frame = spf * channels;
    } else {
      if (analog_per_frame % channels != 0) {
        Fail(4, "analog values per frame (" + std::to_string(analog_per_frame) +
                    ") is not a multiple of ANALOG:USED (" + std::to_string(channels) + ")");
      }
      spf = analog_per_frame / channels;
    }
  } else {
    analog_per_frame = 0;  // no channels: the header word is inconsistent, trust ANALOG:USED
  }
  return {channels, spf, analog_per_frame};
}

C3dReader::RotationLayout C3dReader::ReadRotationLayout(double rate) const {
  RotationLayout layout;
  const C3dParameter* used = Param("ROTATION", "USED");
  if (!used) return layout;
  layout.used = ParamInt(*used);
  if (layout.used < 0) {
    Fail(At(*used), "ROTATION:USED is negative (" + std::to_string(layout.used) + ")");
  }
  if (layout.used == 0) return layout;
  if (const C3dParameter* ratio = Param("ROTATION", "RATIO")) {
    layout.ratio = ParamInt(*ratio);
    if (layout.ratio < 1 || layout.ratio > 32767) {
      Fail(At(*ratio), "ROTATION:RATIO is " + std::to_string(layout.ratio) +
                           " (rotation samples per frame must be 1 to 32767)");
    }
  } else if (const C3dParameter* r = Param("ROTATION", "RATE")) {
    const double v = ParamDouble(*r) / rate;
    if (!std::isfinite(v) || v < 0.5 || v >= 32767.5) {
      Fail(At(*r), "ROTATION:RATE is " + FormatNumber(ParamDouble(*r)) +
                       " Hz: not 1 to 32767 samples per frame at " + FormatNumber(rate) + " Hz");
    }
    layout.ratio = std::llround(v);
  }
  const C3dParameter* start = Param("ROTATION", "DATA_START");
  if (!start)
    Fail(At(*used),
         "ROTATION:USED is " + std::to_string(layout.used) + " but ROTATION:DATA_START is missing");
  const int block = ParamUint16(*start);
  layout.data_start_at = At(*start);
  if (block < 2) {
    Fail(layout.data_start_at, "ROTATION:DATA_START block is " + std::to_string(block));
  }
  layout.data_pos = static_cast<std::size_t>(block - 1) * kBlock;
  if (layout.data_pos > size_) {
    Fail(layout.data_start_at,
         "ROTATION:DATA_START block " + std::to_string(block) + " is beyond the end of the file");
  }
  return layout;
}

void C3dReader::CheckRotationData(const RotationLayout& layout, std::int64_t frames,
                                  std::size_t point_data_end) const {
  if (layout.data_pos < point_data_end) {
    Fail(layout.data_start_at, "ROTATION:DATA_START (byte " + std::to_string(layout.data_pos) +
                                   ") lies inside the point/analog data, which end at byte " +
                                   std::to_string(point_data_end));
  }
  // ≤ 65535 · 32767 · 68 bytes: no overflow in 64 bits.
  const std::uint64_t frame_bytes =
      static_cast<std::uint64_t>(layout.ratio) * static_cast<std::uint64_t>(layout.used) * 17 * 4;
  const std::uint64_t available = size_ - layout.data_pos;
  if (static_cast<std::uint64_t>(frames) > available / frame_bytes) {
    Fail(layout.data_start_at,
         std::to_string(frames) + " frames of " + std::to_string(frame_bytes) +
             " rotation bytes do not fit in the " + std::to_string(available) +
             " bytes after ROTATION:DATA_START (file truncated, or ROTATION:USED too large?)");
  }
}

void C3dReader::ReadRotations(const RotationLayout& layout, std::size_t frames, double rate,
                              double m_per_unit, C3dRotations* out) const {
  const auto used = static_cast<std::size_t>(layout.used);
  const auto ratio = static_cast<std::size_t>(layout.ratio);
  out->samples_per_frame = static_cast<int>(layout.ratio);
  out->rate_hz = rate * static_cast<double>(layout.ratio);
  out->labels = StringList("ROTATION", "LABELS", used);
  for (std::size_t r = out->labels.size(); r < used; ++r) {
    out->labels.push_back("ROTATION" + std::to_string(r + 1));
  }
  out->descriptions = StringList("ROTATION", "DESCRIPTIONS", used);
  out->descriptions.resize(used);
  const std::size_t n = frames * ratio * used;
  out->poses.assign(n, Eigen::Matrix4d::Constant(std::numeric_limits<double>::quiet_NaN()));
  out->reliability.assign(n, -1.0);
  const std::uint8_t* p = b_ + layout.data_pos;
  for (std::size_t i = 0; i < n; ++i, p += 17 * 4) {
    Eigen::Matrix4d m;
    for (int k = 0; k < 16; ++k) m(k % 4, k / 4) = codec_.F32(p + 4 * k);  // column-major
    const double reliability = codec_.F32(p + 64);
    if (!m.allFinite() || !std::isfinite(reliability) || reliability < 0.0) continue;
    m.topRightCorner<3, 1>() *= m_per_unit;
    out->poses[i] = m;
    out->reliability[i] = reliability;
  }
}

void C3dReader::CheckDataSize(std::int64_t frames, int points, std::int64_t analog_values,
                              std::size_t esize, std::size_t data_pos) const {
  const std::uint64_t frame_bytes =
      (4 * static_cast<std::uint64_t>(points) + static_cast<std::uint64_t>(analog_values)) * esize;
  const std::uint64_t available = size_ - data_pos;
  if (frame_bytes == 0) return;  // rotations only: checked by CheckRotationData
  if (static_cast<std::uint64_t>(frames) > available / frame_bytes) {
    Fail(data_pos, std::to_string(frames) + " frames of " + std::to_string(frame_bytes) +
                       " bytes do not fit in the " + std::to_string(available) +
                       " bytes after DATA_START (file truncated?)");
  }
}

LengthUnit C3dReader::ReadUnit() const {
  LengthUnit unit = LengthUnit::kMillimetre;
  if (const C3dParameter* p = Param("POINT", "UNITS")) {
    const std::string text = p->type() == C3dType::kChar ? p->AsString() : std::string("?");
    if (!text.empty() && !ParseLengthUnit(text, &unit)) {
      Fail(At(*p), "unknown POINT:UNITS '" + text + "'");
    }
  }
  return unit;
}

C3dReader::AnalogScaling C3dReader::ReadAnalogScaling(std::size_t nch) const {
  AnalogScaling s{std::vector<double>(nch, 0.0), std::vector<double>(nch, 1.0), false};
  if (const C3dParameter* f = Param("ANALOG", "FORMAT"); f && f->type() == C3dType::kChar) {
    std::string fmt = f->AsString();
    for (char& c : fmt) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    s.is_unsigned = fmt == "UNSIGNED";
  }
  double gen_scale = 1.0;
  if (const C3dParameter* g = Param("ANALOG", "GEN_SCALE")) gen_scale = ParamDouble(*g);
  const std::vector<double> sc = NumberList("ANALOG", "SCALE");
  std::vector<double> off;
  if (const C3dParameter* o = Param("ANALOG", "OFFSET")) {
    std::vector<int> v;
    try {
      v = s.is_unsigned ? o->AsUint16s() : o->AsInts();
    } catch (const Error& e) {
      Fail(At(*o), e.message());
    }
    off.assign(v.begin(), v.end());
  }
  if (!std::isfinite(gen_scale)) {
    Fail(At(*Param("ANALOG", "GEN_SCALE")),
         "ANALOG:GEN_SCALE is " + FormatNumber(gen_scale) + " (must be finite)");
  }
  for (std::size_t c = 0; c < nch; ++c) {
    if (c < off.size()) s.offset[c] = off[c];
    if (c < sc.size() && !std::isfinite(sc[c])) {
      Fail(At(*Param("ANALOG", "SCALE")), "ANALOG:SCALE of channel " + std::to_string(c + 1) +
                                              " is " + FormatNumber(sc[c]) + " (must be finite)");
    }
    s.gain[c] = (c < sc.size() ? sc[c] : 1.0) * gen_scale;
  }
  return s;
}

void C3dReader::ReadAnalogDescription(std::size_t nch, double rate, std::int64_t spf,
                                      std::size_t frames, AnalogChannels* a) const {
  const auto nspf = static_cast<std::size_t>(spf);
  const std::vector<double> ar = NumberList("ANALOG", "RATE");
  a->rate_hz = ar.empty() || !(ar.front() > 0) ? rate * static_cast<double>(spf) : ar.front();
  a->labels = StringList("ANALOG", "LABELS", nch);
  for (std::size_t c = a->labels.size(); c < nch; ++c) {
    a->labels.push_back("ANALOG" + std::to_string(c + 1));
  }
  a->units = StringList("ANALOG", "UNITS", nch);
  a->units.resize(nch);
  a->descriptions = StringList("ANALOG", "DESCRIPTIONS", nch);
  a->descriptions.resize(nch);
  a->samples.resize(static_cast<Eigen::Index>(frames * nspf), static_cast<Eigen::Index>(nch));
}

bool C3dReader::DecodePoint(const std::uint8_t* p, bool is_float, double xyz[3],
                            std::int64_t* w4) const {
  if (!is_float) {
    xyz[0] = codec_.I16(p);
    xyz[1] = codec_.I16(p + 2);
    xyz[2] = codec_.I16(p + 4);
    *w4 = codec_.I16(p + 6);
    return true;
  }
  const float fx = codec_.F32(p), fy = codec_.F32(p + 4), fz = codec_.F32(p + 8);
  const float fw = codec_.F32(p + 12);
  xyz[0] = fx;
  xyz[1] = fy;
  xyz[2] = fz;
  // W4 to an integer first; non-finite, negative or beyond 16 bits ⇒ invalid.
  *w4 = std::isfinite(fw) && fw >= 0.0f && fw < 65536.0f
            ? static_cast<std::int64_t>(std::lround(fw))
            : -1;
  return std::isfinite(fx) && std::isfinite(fy) && std::isfinite(fz);
}

void C3dReader::ReadSamples(std::size_t data_pos, const SampleLayout& layout,
                            const AnalogScaling& scaling, MarkerTrajectories* data) const {
  const double scale = layout.scale;
  const std::size_t esize = layout.esize;
  const bool is_float = layout.is_float;
  const double abs_scale = std::fabs(scale);
  const double coord_factor = (!is_float ? scale : 1.0) * layout.m_per_unit;
  const double residual_factor = abs_scale * layout.m_per_unit;
  const std::uint8_t* p = b_ + data_pos;
  for (std::size_t f = 0; f < layout.frames; ++f) {
    for (std::size_t m = 0; m < layout.points; ++m, p += 4 * esize) {
      double xyz[3];
      std::int64_t w4;
      const bool finite = DecodePoint(p, is_float, xyz, &w4);
      if (w4 < 0 || (w4 & 0x8000) != 0 || w4 > 0xFFFF) continue;  // invalid: stays missing
      if (!finite && !std::isinf(xyz[0]) && !std::isinf(xyz[1]) && !std::isinf(xyz[2])) {
        continue;  // a NaN coordinate: missing
      }
      const Eigen::Vector3d position = Eigen::Vector3d(xyz[0], xyz[1], xyz[2]) * coord_factor;
      if (!position.allFinite()) {
        Fail(static_cast<std::size_t>(p - b_),
             "frame " + std::to_string(f + 1) + ", point " + data->marker_names()[m] +
                 ": a valid point with an infinite coordinate (a missing point has a negative "
                 "residual word or a NaN coordinate)");
      }
      const auto residual_byte = static_cast<int>(w4 & 0xFF);
      const auto mask = static_cast<std::uint64_t>((w4 >> 8) & 0x7F);
      const double residual = residual_byte == 0 ? MarkerTrajectories::kUnknownResidual
                                                 : residual_byte * residual_factor;
      data->SetSample(f, m, position, residual, mask);
    }
    for (std::size_t s = 0; s < layout.samples_per_frame; ++s) {
      const auto row = static_cast<Eigen::Index>(f * layout.samples_per_frame + s);
      for (std::size_t c = 0; c < layout.channels; ++c, p += esize) {
        double raw;
        if (is_float) {
          raw = codec_.F32(p);
        } else if (scaling.is_unsigned) {
          raw = codec_.U16(p);
        } else {
          raw = codec_.I16(p);
        }
        const double value = (raw - scaling.offset[c]) * scaling.gain[c];
        if (std::isinf(value)) {
          Fail(static_cast<std::size_t>(p - b_),
               "frame " + std::to_string(f + 1) + ", analog channel " + data->analog.labels[c] +
                   ": an infinite sample (a missing sample is NaN)");
        }
        data->analog.samples(row, static_cast<Eigen::Index>(c)) = value;
      }
    }
  }
}

void C3dReader::ReadHeaderEvents(C3dFile* out) const {
  const int nev = static_cast<std::int16_t>(HeaderWord(151));
  if (nev <= 0) return;
  const int n = std::min(nev, kMaxHeaderEvents);
  const bool four_char = HeaderWord(150) == kHeaderEventKey;
  for (int i = 0; i < n; ++i) {
    C3dHeaderEvent e;
    e.time_s = HeaderFloat(153 + 2 * i);
    e.displayed = b_[376 + i] != 0;
    const std::size_t width = four_char ? 4 : 2;
    const std::string_view label(reinterpret_cast<const char*>(b_ + 396 + 4 * i), width);
    std::size_t end = label.size();
    while (end > 0 && (label[end - 1] == ' ' || label[end - 1] == '\0')) --end;
    e.label = std::string(label.substr(0, end));
    out->header_events.push_back(std::move(e));
  }
}

void C3dReader::ReadEvents(C3dFile* out) const {
  MarkerTrajectories& data = out->data;
  int event_used = 0;
  if (const C3dParameter* u = Param("EVENT", "USED"); u && u->type() != C3dType::kChar) {
    event_used = std::max(0, ParamInt(*u));
  }
  const C3dParameter* times = Param("EVENT", "TIMES");
  if (event_used > 0 && times && times->type() != C3dType::kChar) {
    const std::vector<double> tv = times->AsDoubles();
    const auto n = std::min<std::size_t>(static_cast<std::size_t>(event_used), tv.size() / 2);
    const std::vector<std::string> ev_labels = StringList("EVENT", "LABELS", n);
    const std::vector<std::string> ev_contexts = StringList("EVENT", "CONTEXTS", n);
    for (std::size_t i = 0; i < n; ++i) {
      Event e;
      e.label = i < ev_labels.size() ? ev_labels[i] : std::string();
      e.context = i < ev_contexts.size() ? ev_contexts[i] : std::string();
      e.time_s = tv[2 * i] * 60.0 + tv[2 * i + 1];
      data.events.push_back(std::move(e));
    }
  } else {
    for (const C3dHeaderEvent& h : out->header_events) {
      data.events.push_back(Event{h.label, {}, h.time_s});
    }
  }
}

C3dFile C3dReader::Read() {
  if (size_ < kBlock) Fail(0, "file is shorter than the 512-byte C3D header");
  if (b_[1] != 0x50) {
    Fail(1, "not a C3D file: header byte 2 is " + std::to_string(b_[1]) + ", expected 80 (0x50)");
  }
  const std::size_t param_block = b_[0];
  if (param_block < 2) Fail(0, "parameter section block number is " + std::to_string(param_block));
  const std::size_t section = (param_block - 1) * kBlock;
  Need(section, 4, "the parameter section header");
  C3dFile out;
  out.processor = ReadProcessor(section);
  codec_ = Codec(out.processor);
  ReadParameters(section, &out.parameters);
  params_ = &out.parameters;

  const int points = ReadPointLayout(&out);
  const std::size_t esize = out.storage == C3dStorage::kFloat ? 4 : 2;
  const std::size_t data_pos = ReadDataStart(&out);
  const double rate = ReadRate();
  const std::int64_t frames = ReadFrameCount(&out);
  const AnalogLayout analog = ReadAnalogLayout(rate);
  const int channels = analog.channels;
  const std::int64_t spf = analog.samples_per_frame;
  out.analog_samples_per_frame = static_cast<int>(spf);
  const RotationLayout rotation = ReadRotationLayout(rate);
  if (points == 0 && channels == 0 && rotation.used == 0) {
    Fail(2, "the file holds neither points nor analog channels (nor rotations)");
  }
  CheckDataSize(frames, points, analog.values_per_frame, esize, data_pos);
  if (rotation.used > 0) {
    const std::size_t point_data_end =
        data_pos + static_cast<std::size_t>(frames) *
                       (4 * static_cast<std::size_t>(points) +
                        static_cast<std::size_t>(analog.values_per_frame)) *
                       esize;
    CheckRotationData(rotation, frames, point_data_end);
  }
  const auto nframes = static_cast<std::size_t>(frames);
  out.last_frame = static_cast<int>(
      std::min<std::int64_t>(out.first_frame + frames - 1, std::numeric_limits<int>::max()));

  // Units, labels, the trajectories' frame and time layout.
  const LengthUnit unit = ReadUnit();
  const double m_per_unit = MetresPer(unit);
  const auto npoints = static_cast<std::size_t>(points);
  std::vector<std::string> labels = StringList("POINT", "LABELS", npoints);
  for (std::size_t i = labels.size(); i < npoints; ++i) {
    labels.push_back("POINT" + std::to_string(i + 1));
  }
  std::vector<std::string> descriptions = StringList("POINT", "DESCRIPTIONS", npoints);
  MarkerTrajectories& data = out.data;
  data = MarkerTrajectories(nframes, std::move(labels),
                            TimeBase::Constant(rate, (out.first_frame - 1) / rate));
  data.set_source_unit(unit);
  for (std::size_t i = 0; i < descriptions.size(); ++i) {
    data.set_marker_description(i, std::move(descriptions[i]));
  }

  const auto nch = static_cast<std::size_t>(channels);
  AnalogScaling scaling{std::vector<double>(nch, 0.0), std::vector<double>(nch, 1.0), false};
  if (nch > 0) {
    scaling = ReadAnalogScaling(nch);
    ReadAnalogDescription(nch, rate, spf, nframes, &data.analog);
  }
  SampleLayout layout;
  layout.frames = nframes;
  layout.points = npoints;
  layout.channels = nch;
  layout.samples_per_frame = static_cast<std::size_t>(spf);
  layout.esize = esize;
  layout.is_float = out.storage == C3dStorage::kFloat;
  layout.scale = out.point_scale;
  layout.m_per_unit = m_per_unit;
  ReadSamples(data_pos, layout, scaling, &data);
  if (rotation.used > 0) ReadRotations(rotation, nframes, rate, m_per_unit, &out.rotations);
  ReadHeaderEvents(&out);
  ReadEvents(&out);
  return out;
}

}  // namespace

C3dFile ParseC3d(std::string_view bytes, const std::string& file_name_for_errors) {
  return C3dReader(bytes, file_name_for_errors).Read();
}

C3dFile ReadC3d(const std::string& path) { return ParseC3d(ReadFileToString(path), path); }

}  // namespace kt
