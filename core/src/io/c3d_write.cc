// C3D writer: header, parameter section (kept parameters plus the ones the writer owns),
// data section, padded to 512-byte blocks.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "c3d_codec.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/file_util.h"
#include "text_parse.h"

namespace kt {

namespace {

using c3d_internal::Codec;

constexpr std::size_t kBlock = 512;
constexpr int kMaxPerParameter = 255;  // strings per LABELS parameter
constexpr int kMaxHeaderEvents = 18;
constexpr double kInt16Range = 32000.0;  // int16 full scale used, with a margin below 32767

std::string Upper(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return out;
}

std::uint8_t ProcessorByte(C3dProcessor p) {
  switch (p) {
    case C3dProcessor::kIntel:
      return 84;
    case C3dProcessor::kDec:
      return 85;
    case C3dProcessor::kMips:
      return 86;
  }
  return 84;
}

// The smallest 1·10^k, 2·10^k or 5·10^k that is ≥ x (x > 0).
double NiceCeil(double x) {
  const double k = std::floor(std::log10(x));
  for (int e = static_cast<int>(k) - 1; e <= static_cast<int>(k) + 1; ++e) {
    for (double m : {1.0, 2.0, 5.0}) {
      const double v = m * std::pow(10.0, e);
      if (v >= x * (1.0 - 1e-12)) return v;
    }
  }
  return std::pow(10.0, k + 1);
}

// Sets group:NAME, NAME2, ... with at most 255 strings each; removes stale continuations.
void SetStringList(C3dParameters* params, const std::string& group, const std::string& name,
                   const std::vector<std::string>& values, int min_length) {
  std::size_t done = 0;
  int k = 1;
  do {
    const std::size_t n = std::min<std::size_t>(kMaxPerParameter, values.size() - done);
    std::vector<std::string> part(values.begin() + static_cast<std::ptrdiff_t>(done),
                                  values.begin() + static_cast<std::ptrdiff_t>(done + n));
    for (const std::string& s : part) {
      if (s.size() > 255) {
        throw Error::Usage(group + ":" + name + " entry '" + s.substr(0, 20) +
                           "...' is longer than 255 characters");
      }
    }
    params->Set(
        C3dParameter::Strings(group, k == 1 ? name : name + std::to_string(k), part, min_length));
    done += n;
    ++k;
  } while (done < values.size());
  // Continuations beyond what is needed now (NAME<k>, k ≥ current).
  std::vector<std::string> stale;
  const std::string upper_group = Upper(group);
  const std::string upper_name = Upper(name);
  for (const C3dParameter& p : params->parameters()) {
    if (Upper(p.group()) != upper_group) continue;
    const std::string pn = Upper(p.name());
    if (pn.size() <= upper_name.size() || pn.compare(0, upper_name.size(), upper_name) != 0) {
      continue;
    }
    const std::string suffix = pn.substr(upper_name.size());
    if (!std::all_of(suffix.begin(), suffix.end(),
                     [](unsigned char c) { return std::isdigit(c) != 0; })) {
      continue;
    }
    const int index = std::atoi(suffix.c_str());
    if (index >= k) stale.push_back(p.name());
  }
  for (const std::string& s : stale) params->Remove(group, s);
}

// Int16 parameter from an unsigned 16-bit count (stored as its bit pattern).
C3dParameter Uint16Param(const std::string& group, const std::string& name, std::uint32_t v) {
  return C3dParameter::Int16(group, name, static_cast<std::int16_t>(static_cast<std::uint16_t>(v)));
}

std::vector<std::uint8_t> EncodeParameterData(const C3dParameter& p, const Codec& codec) {
  std::vector<std::uint8_t> out(p.data().size());
  const std::uint8_t* src = p.data().data();
  if (p.type() == C3dType::kInt16) {
    for (std::size_t i = 0; i + 1 < out.size(); i += 2) {
      std::int16_t v;
      std::memcpy(&v, src + i, 2);
      codec.PutI16(out.data() + i, v);
    }
  } else if (p.type() == C3dType::kFloat) {
    for (std::size_t i = 0; i + 3 < out.size(); i += 4) {
      float v;
      std::memcpy(&v, src + i, 4);
      codec.PutF32(out.data() + i, v);
    }
  } else if (!out.empty()) {
    std::memcpy(out.data(), src, out.size());
  }
  return out;
}

void CheckName(const std::string& name, const std::string& what) {
  if (name.empty() || name.size() > 127) {
    throw Error::Usage("C3D " + what + " name '" + name + "' must have 1..127 characters");
  }
}

// The parameter section: 4-byte header then records, padded to whole blocks.
std::string SerializeParameters(const C3dParameters& params, const Codec& codec) {
  std::string out(4, '\0');
  out[0] = 1;
  out[1] = 0x50;
  out[3] = static_cast<char>(ProcessorByte(codec.processor()));
  const auto put_offset = [&](std::size_t offset_pos, std::size_t record_end) {
    const std::size_t offset = record_end - offset_pos;
    if (offset > 32767) {
      throw Error::Usage("a C3D parameter record is longer than 32767 bytes");
    }
    std::uint8_t b[2];
    codec.PutI16(b, static_cast<std::int16_t>(offset));
    out[offset_pos] = static_cast<char>(b[0]);
    out[offset_pos + 1] = static_cast<char>(b[1]);
  };
  const auto description = [](const std::string& d) {
    return d.size() > 255 ? d.substr(0, 255) : d;
  };
  std::size_t previous = 0;  // offset field of the previous record (0 = none)
  const auto& groups = params.groups();
  if (groups.size() > 127) throw Error::Usage("a C3D file holds at most 127 parameter groups");
  for (std::size_t gi = 0; gi < groups.size(); ++gi) {
    const C3dGroup& g = groups[gi];
    CheckName(g.name, "group");
    const auto id = static_cast<std::int8_t>(gi + 1);
    const std::string upper = Upper(g.name);
    // Group record.
    if (previous) put_offset(previous, out.size());
    const auto nchar = static_cast<std::int8_t>(g.locked ? -static_cast<int>(g.name.size())
                                                         : static_cast<int>(g.name.size()));
    out.push_back(static_cast<char>(nchar));
    out.push_back(static_cast<char>(-id));
    out += g.name;
    previous = out.size();
    out.append(2, '\0');
    const std::string gd = description(g.description);
    out.push_back(static_cast<char>(gd.size()));
    out += gd;
    for (const C3dParameter& p : params.parameters()) {
      if (Upper(p.group()) != upper) continue;
      CheckName(p.name(), "parameter");
      put_offset(previous, out.size());
      const int len = static_cast<int>(p.name().size());
      out.push_back(static_cast<char>(static_cast<std::int8_t>(p.locked() ? -len : len)));
      out.push_back(static_cast<char>(id));
      out += p.name();
      previous = out.size();
      out.append(2, '\0');
      out.push_back(static_cast<char>(static_cast<std::int8_t>(p.type())));
      out.push_back(static_cast<char>(p.dims().size()));
      for (int d : p.dims()) out.push_back(static_cast<char>(d));
      const std::vector<std::uint8_t> data = EncodeParameterData(p, codec);
      out.append(reinterpret_cast<const char*>(data.data()), data.size());
      const std::string pd = description(p.description());
      out.push_back(static_cast<char>(pd.size()));
      out += pd;
    }
  }
  // The last record keeps offset 0: the end of the records.
  const std::size_t blocks = (out.size() + kBlock - 1) / kBlock;
  if (blocks > 255) throw Error::Usage("the C3D parameter section needs more than 255 blocks");
  out.resize(blocks * kBlock, '\0');
  out[2] = static_cast<char>(blocks);
  return out;
}

// Throws kt::Error (kUsage) unless data fit a C3D file: 1 … 2^24 frames, at most 32767 points,
// a constant frame rate.
void CheckWritable(const MarkerTrajectories& data) {
  const std::size_t frames = data.num_frames();
  const std::size_t markers = data.num_markers();
  if (frames == 0) throw Error::Usage("cannot write a C3D file without frames");
  if (frames > (1u << 24)) throw Error::Usage("a C3D file holds at most 2^24 frames here");
  if (markers > 32767) throw Error::Usage("a C3D file holds at most 32767 points");
  if (!data.time_base().is_constant()) {
    throw Error::Usage("C3D needs a constant frame rate; the data has explicit timestamps");
  }
  // The rate is stored as a 32-bit float; the reader requires it positive and finite.
  const float rate = static_cast<float>(data.time_base().rate_hz());
  if (!std::isfinite(rate) || !(rate > 0.0f)) {
    char text[64];
    std::snprintf(text, sizeof text, "%g", data.time_base().rate_hz());
    throw Error::Usage(std::string("the frame rate ") + text +
                       " Hz cannot be stored in a C3D file (a positive 32-bit float)");
  }
}

// The analog samples per point frame (0 without channels): the analog rate must be a whole
// multiple of the frame rate `rate` (Hz), the samples frames·spf × channels and finite, at most
// 255 channels and 65535 values per frame; throws kt::Error (kUsage) otherwise.
std::size_t AnalogSamplesPerFrame(const AnalogChannels& analog, double rate, std::size_t frames) {
  const std::size_t channels = analog.num_channels();
  if (channels == 0) return 0;
  if (channels > kMaxPerParameter) {
    throw Error::Usage("writing more than 255 analog channels is not supported");
  }
  const double ratio = analog.rate_hz / rate;
  if (!std::isfinite(ratio) || ratio < 0.5 || std::fabs(ratio - std::round(ratio)) > 1e-6 * ratio) {
    throw Error::Usage("analog rate " + FormatNumber(analog.rate_hz) +
                       " Hz is not a whole multiple of the frame rate " + FormatNumber(rate) +
                       " Hz");
  }
  if (ratio > 65535.0) throw Error::Usage("more than 65535 analog samples per frame");
  const auto spf = static_cast<std::size_t>(std::lround(ratio));
  if (analog.num_samples() != frames * spf ||
      static_cast<std::size_t>(analog.samples.cols()) != channels) {
    throw Error::Usage("analog samples are " + std::to_string(analog.samples.rows()) + "×" +
                       std::to_string(analog.samples.cols()) + ", expected " +
                       std::to_string(frames * spf) + "×" + std::to_string(channels));
  }
  if (!analog.samples.allFinite()) throw Error::Usage("analog samples must be finite");
  if (channels * spf > 65535) throw Error::Usage("more than 65535 analog values per frame");
  return spf;
}

// The largest absolute coordinate and residual of the valid finite samples, in output units.
struct PointRange {
  double max_abs = 0.0;
  double max_residual = 0.0;
  bool any_residual = false;
};

// The PointRange of data with units_per_m output units per metre.
PointRange ScanPointRange(const MarkerTrajectories& data, double units_per_m) {
  PointRange range;
  for (std::size_t i = 0; i < data.num_frames() * data.num_markers(); ++i) {
    if (!data.validity()[i]) continue;
    const Eigen::Vector3d& x = data.positions()[i];
    if (!x.allFinite()) continue;
    range.max_abs = std::max(range.max_abs, x.cwiseAbs().maxCoeff() * units_per_m);
    const double r = data.residuals()[i];
    if (std::isfinite(r)) {
      range.any_residual = true;
      range.max_residual = std::max(range.max_residual, std::fabs(r) * units_per_m);
    }
  }
  return range;
}

// POINT:SCALE as stored (> 0 int16: output units per step over the coordinate range; < 0 float:
// the residual step, at least 0.001 mm); throws kt::Error (kUsage) when the coordinates or the
// analog samples exceed the float range or no scale fits.
float ChoosePointScale(const PointRange& range, const AnalogChannels& analog, bool is_float,
                       double units_per_m, LengthUnit unit) {
  constexpr double kFloatMax = std::numeric_limits<float>::max();
  if (range.max_abs > kFloatMax) {
    throw Error::Usage("a coordinate is too large for a C3D file (" + FormatNumber(range.max_abs) +
                       " " + std::string(ToString(unit)) + ")");
  }
  if (analog.num_channels() > 0 && analog.samples.cwiseAbs().maxCoeff() > kFloatMax) {
    throw Error::Usage("an analog sample is too large for a C3D file");
  }
  float scale;
  if (is_float) {
    const double floor_scale = 1e-6 * units_per_m;  // 0.001 mm
    const double s = range.any_residual ? std::max(range.max_residual / 255.0, floor_scale)
                                        : 1e-5 * units_per_m;  // 0.01 mm
    scale = -static_cast<float>(NiceCeil(s));
  } else {
    // At least 1 nm per step, so that the scale stays a normal float in every unit.
    scale = static_cast<float>(range.max_abs > 0
                                   ? std::max(range.max_abs / kInt16Range, 1e-9 * units_per_m)
                                   : 1e-5 * units_per_m);
  }
  if (!std::isfinite(scale) || scale == 0.0f) {
    throw Error::Usage("no POINT:SCALE fits the data range (residuals too large?)");
  }
  return scale;
}

// Per channel ANALOG:SCALE (channel units per int16 step over its range; 1 for float storage).
std::vector<float> AnalogScales(const AnalogChannels& analog, bool is_float) {
  const std::size_t channels = analog.num_channels();
  std::vector<float> analog_scale(channels, 1.0f);
  if (!is_float) {
    for (std::size_t c = 0; c < channels; ++c) {
      const double m = analog.samples.col(static_cast<Eigen::Index>(c)).cwiseAbs().maxCoeff();
      if (m > 0) analog_scale[c] = static_cast<float>(std::max(m / kInt16Range, 1e-30));
    }
  }
  return analog_scale;
}

// The POINT parameters the writer owns (DATA_START 0, patched later; rate in Hz).
void SetPointParameters(const MarkerTrajectories& data, float scale, double rate, LengthUnit unit,
                        C3dParameters* params) {
  const std::size_t frames = data.num_frames();
  params->Set(C3dParameter::Int16("POINT", "USED", static_cast<std::int16_t>(data.num_markers())));
  params->Set(C3dParameter::Float("POINT", "SCALE", scale));
  params->Set(C3dParameter::Float("POINT", "RATE", static_cast<float>(rate)));
  params->Set(C3dParameter::Int16("POINT", "DATA_START", 0));  // patched below
  if (frames >= 65535) {
    params->Set(Uint16Param("POINT", "FRAMES", 65535));
    params->Set(C3dParameter::Float("POINT", "LONG_FRAMES", static_cast<float>(frames)));
  } else {
    params->Set(Uint16Param("POINT", "FRAMES", static_cast<std::uint32_t>(frames)));
    params->Remove("POINT", "LONG_FRAMES");
  }
  SetStringList(params, "POINT", "LABELS", data.marker_names(), 4);
  SetStringList(params, "POINT", "DESCRIPTIONS", data.marker_descriptions(), 1);
  params->Set(C3dParameter::String("POINT", "UNITS", ToString(unit)));
}

// The ANALOG parameters the writer owns (rate in Hz: the analog rate, else the frame rate).
void SetAnalogParameters(const AnalogChannels& analog, const std::vector<float>& analog_scale,
                         double rate, C3dParameters* params) {
  const std::size_t channels = analog.num_channels();
  params->Set(C3dParameter::Int16("ANALOG", "USED", static_cast<std::int16_t>(channels)));
  std::vector<std::string> labels = analog.labels;
  std::vector<std::string> units = analog.units;
  std::vector<std::string> descriptions = analog.descriptions;
  units.resize(channels);
  descriptions.resize(channels);
  SetStringList(params, "ANALOG", "LABELS", labels, 4);
  SetStringList(params, "ANALOG", "UNITS", units, 4);
  SetStringList(params, "ANALOG", "DESCRIPTIONS", descriptions, 1);
  params->Set(C3dParameter::Floats("ANALOG", "SCALE", analog_scale));
  params->Set(C3dParameter::Int16s("ANALOG", "OFFSET", std::vector<std::int16_t>(channels, 0)));
  params->Set(C3dParameter::Float("ANALOG", "GEN_SCALE", 1.0f));
  params->Set(C3dParameter::Float("ANALOG", "RATE",
                                  static_cast<float>(channels > 0 ? analog.rate_hz : rate)));
  params->Set(C3dParameter::String("ANALOG", "FORMAT", "SIGNED"));
  params->Set(C3dParameter::Int16("ANALOG", "BITS", 16));
}

// TRIAL:ACTUAL_START_FIELD and ACTUAL_END_FIELD (1-based frames, as two 16-bit halves).
void SetTrialParameters(std::uint32_t first_frame, std::uint32_t last_frame,
                        C3dParameters* params) {
  params->Set(C3dParameter::Int16s("TRIAL", "ACTUAL_START_FIELD",
                                   {static_cast<std::int16_t>(first_frame & 0xFFFF),
                                    static_cast<std::int16_t>(first_frame >> 16)}));
  params->Set(C3dParameter::Int16s("TRIAL", "ACTUAL_END_FIELD",
                                   {static_cast<std::int16_t>(last_frame & 0xFFFF),
                                    static_cast<std::int16_t>(last_frame >> 16)}));
}

// The EVENT group (USED, LABELS, CONTEXTS, TIMES as minutes and seconds) when there are events
// or the kept parameters have the group; kept EVENT parameters not sized per event are removed.
// Throws kt::Error (kUsage) for more than 255 events.
void SetEventParameters(const std::vector<Event>& events, C3dParameters* params) {
  const std::size_t nev = events.size();
  if (nev == 0 && !params->FindGroup("EVENT")) return;
  if (nev > kMaxPerParameter) throw Error::Usage("a C3D file holds at most 255 events here");
  std::vector<std::string> labels, contexts;
  std::vector<float> times;
  for (const Event& e : events) {
    labels.push_back(e.label);
    contexts.push_back(e.context);
    const double minutes = std::floor(e.time_s / 60.0);
    times.push_back(static_cast<float>(minutes));
    times.push_back(static_cast<float>(e.time_s - 60.0 * minutes));
  }
  params->AddGroup("EVENT", "Event parameters");
  params->Set(C3dParameter::Int16("EVENT", "USED", static_cast<std::int16_t>(nev)));
  params->Set(C3dParameter::Strings("EVENT", "LABELS", labels, 4));
  params->Set(C3dParameter::Strings("EVENT", "CONTEXTS", contexts, 4));
  params->Set(C3dParameter::FloatArray("EVENT", "TIMES", {2, static_cast<int>(nev)}, times));
  std::vector<std::string> stale;
  for (const C3dParameter& p : params->parameters()) {
    if (Upper(p.group()) != "EVENT") continue;
    const std::string n = Upper(p.name());
    if (n == "USED" || n == "LABELS" || n == "CONTEXTS" || n == "TIMES") continue;
    if (p.dims().empty() || static_cast<std::size_t>(p.dims().back()) != nev) {
      stale.push_back(p.name());
    }
  }
  for (const std::string& s : stale) params->Remove("EVENT", s);
}

// What the 512-byte header records.
struct HeaderFields {
  std::size_t markers = 0, channels = 0, samples_per_frame = 0, data_start = 0;
  std::uint32_t first_frame = 1, last_frame = 1;
  float scale = -1.0f;
  double rate = 0.0;  // Hz
};

// The header block: key, counts, frame range, scale, DATA_START, rate and the first 18 events
// (times in s, 4-character labels).
std::string SerializeHeader(const HeaderFields& f, const std::vector<Event>& events,
                            const Codec& codec) {
  std::string out(kBlock, '\0');
  auto* h = reinterpret_cast<std::uint8_t*>(out.data());
  const auto word = [&](int w, std::uint32_t v) {
    codec.PutU16(h + 2 * (w - 1), static_cast<std::uint16_t>(std::min<std::uint32_t>(v, 65535)));
  };
  h[0] = 2;
  h[1] = 0x50;
  word(2, static_cast<std::uint32_t>(f.markers));
  word(3, static_cast<std::uint32_t>(f.channels * f.samples_per_frame));
  word(4, f.first_frame);
  word(5, f.last_frame);
  word(6, 0);
  codec.PutF32(h + 12, f.scale);
  word(9, static_cast<std::uint32_t>(f.data_start));
  word(10, static_cast<std::uint32_t>(f.samples_per_frame));
  codec.PutF32(h + 20, static_cast<float>(f.rate));
  word(150, 12345);
  const int header_events =
      static_cast<int>(std::min<std::size_t>(events.size(), kMaxHeaderEvents));
  word(151, static_cast<std::uint32_t>(header_events));
  for (int i = 0; i < header_events; ++i) {
    const Event& e = events[static_cast<std::size_t>(i)];
    codec.PutF32(h + 304 + 4 * i, static_cast<float>(e.time_s));
    h[376 + i] = 1;  // displayed
    std::string label = e.label.substr(0, 4);
    label.resize(4, ' ');
    std::memcpy(h + 396 + 4 * i, label.data(), 4);
  }
  return out;
}

// Encodes sample i of data at p (4 values of 4 bytes float or 2 bytes int16; coordinates times
// coord_factor, residual bytes of residual_factor per metre; invalid: W4 = −1).
void EncodePoint(const MarkerTrajectories& data, std::size_t i, bool is_float, double coord_factor,
                 double residual_factor, const Codec& codec, std::uint8_t* p) {
  const Eigen::Vector3d& x = data.positions()[i];
  const bool valid = data.validity()[i] != 0 && x.allFinite();
  std::uint32_t w4 = 0;
  if (valid) {
    const double r = data.residuals()[i];
    std::uint32_t rb = 0;
    if (std::isfinite(r)) {
      rb = static_cast<std::uint32_t>(
          std::clamp(std::round(std::fabs(r) * residual_factor), 1.0, 255.0));
    }
    w4 = static_cast<std::uint32_t>(data.camera_masks()[i] & 0x7F) << 8 | rb;
  }
  if (is_float) {
    for (int k = 0; k < 3; ++k) {
      codec.PutF32(p + 4 * k, valid ? static_cast<float>(x[k] * coord_factor) : 0.0f);
    }
    codec.PutF32(p + 12, valid ? static_cast<float>(w4) : -1.0f);
  } else {
    for (int k = 0; k < 3; ++k) {
      const double v = valid ? std::round(x[k] * coord_factor) : 0.0;
      codec.PutI16(p + 2 * k, static_cast<std::int16_t>(std::clamp(v, -32767.0, 32767.0)));
    }
    codec.PutI16(p + 6, valid ? static_cast<std::int16_t>(w4) : std::int16_t{-1});
  }
}

// Appends the data section (every frame's points, then its spf analog samples per channel,
// padded to whole blocks) to out; scale is POINT:SCALE as stored, units_per_m the output units
// per metre.
void AppendData(const MarkerTrajectories& data, std::size_t spf, bool is_float, float scale,
                double units_per_m, const std::vector<float>& analog_scale, const Codec& codec,
                std::string* out) {
  const std::size_t frames = data.num_frames();
  const std::size_t markers = data.num_markers();
  const AnalogChannels& analog = data.analog;
  const std::size_t channels = analog.num_channels();
  const std::size_t esize = is_float ? 4 : 2;
  const double abs_scale = std::fabs(static_cast<double>(scale));
  const std::size_t frame_bytes = (4 * markers + channels * spf) * esize;
  const std::size_t data_bytes = frames * frame_bytes;
  const std::size_t data_pos = out->size();
  out->resize(data_pos + (data_bytes + kBlock - 1) / kBlock * kBlock, '\0');
  auto* p = reinterpret_cast<std::uint8_t*>(out->data()) + data_pos;
  const double coord_factor = is_float ? units_per_m : units_per_m / static_cast<double>(scale);
  const double residual_factor = units_per_m / abs_scale;
  for (std::size_t f = 0; f < frames; ++f) {
    for (std::size_t m = 0; m < markers; ++m, p += 4 * esize) {
      EncodePoint(data, f * markers + m, is_float, coord_factor, residual_factor, codec, p);
    }
    for (std::size_t s = 0; s < spf; ++s) {
      const auto row = static_cast<Eigen::Index>(f * spf + s);
      for (std::size_t c = 0; c < channels; ++c, p += esize) {
        const double v = analog.samples(row, static_cast<Eigen::Index>(c));
        if (is_float) {
          codec.PutF32(p, static_cast<float>(v));
        } else {
          const double raw = std::round(v / static_cast<double>(analog_scale[c]));
          codec.PutI16(p, static_cast<std::int16_t>(std::clamp(raw, -32767.0, 32767.0)));
        }
      }
    }
  }
}

// Throws kt::Error (kUsage) unless `rot` (non-empty) fits the frames: rate = samples per frame
// × frame rate, frames · samples per frame · rotations poses and reliabilities, at most 32767
// rotations, labels and descriptions per rotation.
void CheckRotations(const C3dRotations& rot, double rate, std::size_t frames) {
  const std::size_t n = rot.num_rotations();
  if (n > 32767) throw Error::Usage("a C3D file holds at most 32767 rotations");
  if (rot.samples_per_frame < 1 || rot.samples_per_frame > 32767) {
    throw Error::Usage("rotation samples per frame must be 1 to 32767, not " +
                       std::to_string(rot.samples_per_frame));
  }
  const double expected = rate * rot.samples_per_frame;
  if (!(std::fabs(rot.rate_hz - expected) <= 1e-6 * expected)) {
    throw Error::Usage("rotation rate " + FormatNumber(rot.rate_hz) + " Hz is not " +
                       std::to_string(rot.samples_per_frame) + " × the frame rate " +
                       FormatNumber(rate) + " Hz");
  }
  const std::size_t samples = frames * static_cast<std::size_t>(rot.samples_per_frame) * n;
  if (rot.poses.size() != samples || rot.reliability.size() != samples) {
    throw Error::Usage("rotations hold " + std::to_string(rot.poses.size()) + " poses and " +
                       std::to_string(rot.reliability.size()) + " reliabilities, expected " +
                       std::to_string(samples) + " (frames × samples per frame × rotations)");
  }
  if (rot.descriptions.size() > n) {
    throw Error::Usage("more rotation descriptions than rotations");
  }
}

// The ROTATION parameters the writer owns (DATA_START 0, patched later; rate in Hz).
void SetRotationParameters(const C3dRotations& rot, std::size_t frames, C3dParameters* params) {
  params->AddGroup("ROTATION", "Rotation (4x4 pose) parameters");
  params->Set(
      C3dParameter::Int16("ROTATION", "USED", static_cast<std::int16_t>(rot.num_rotations())));
  params->Set(C3dParameter::Int16("ROTATION", "DATA_START", 0));  // patched below
  params->Set(
      C3dParameter::Int16("ROTATION", "RATIO", static_cast<std::int16_t>(rot.samples_per_frame)));
  params->Set(C3dParameter::Float("ROTATION", "RATE", static_cast<float>(rot.rate_hz)));
  params->Set(Uint16Param("ROTATION", "FRAMES",
                          static_cast<std::uint32_t>(std::min<std::size_t>(frames, 65535))));
  std::vector<std::string> descriptions = rot.descriptions;
  descriptions.resize(rot.num_rotations());
  SetStringList(params, "ROTATION", "LABELS", rot.labels, 4);
  SetStringList(params, "ROTATION", "DESCRIPTIONS", descriptions, 1);
}

// Appends the rotation section (every sample's rotations: 16 matrix values column by column,
// translations times units_per_m, then the reliability, all float32; invalid samples 16 NaN, or
// 0 for DEC, and −1), padded to whole blocks, to out. Throws kt::Error (kUsage) for a value
// beyond the float range.
void AppendRotations(const C3dRotations& rot, double units_per_m, const Codec& codec,
                     std::string* out) {
  constexpr double kFloatMax = std::numeric_limits<float>::max();
  const std::size_t n = rot.poses.size();
  const std::size_t pos = out->size();
  out->resize(pos + (n * 68 + kBlock - 1) / kBlock * kBlock, '\0');
  auto* p = reinterpret_cast<std::uint8_t*>(out->data()) + pos;
  const float invalid_value =
      codec.processor() == C3dProcessor::kDec ? 0.0f : std::numeric_limits<float>::quiet_NaN();
  for (std::size_t i = 0; i < n; ++i, p += 68) {
    Eigen::Matrix4d m = rot.poses[i];
    const double reliability = rot.reliability[i];
    const bool valid = std::isfinite(reliability) && reliability >= 0.0 && m.allFinite();
    if (valid) {
      m.topRightCorner<3, 1>() *= units_per_m;
      if (m.cwiseAbs().maxCoeff() > kFloatMax || reliability > kFloatMax) {
        throw Error::Usage("a rotation value is too large for a C3D file");
      }
    }
    for (int k = 0; k < 16; ++k) {
      codec.PutF32(p + 4 * k, valid ? static_cast<float>(m(k % 4, k / 4)) : invalid_value);
    }
    codec.PutF32(p + 64, valid ? static_cast<float>(reliability) : -1.0f);
  }
}

}  // namespace

std::string SerializeC3d(const MarkerTrajectories& data, const C3dWriteOptions& options,
                         const C3dParameters* keep, const C3dRotations* rotations) {
  const Codec codec(options.processor);
  CheckWritable(data);
  const std::size_t frames = data.num_frames();
  const double rate = data.time_base().rate_hz();
  const LengthUnit unit = options.unit.value_or(data.source_unit());
  const double units_per_m = 1.0 / MetresPer(unit);
  const bool is_float = options.storage == C3dStorage::kFloat;
  const std::size_t spf = AnalogSamplesPerFrame(data.analog, rate, frames);
  const float scale =
      ChoosePointScale(ScanPointRange(data, units_per_m), data.analog, is_float, units_per_m, unit);
  const bool has_rotations = rotations && !rotations->empty();
  if (has_rotations) CheckRotations(*rotations, rate, frames);

  C3dParameters params = keep ? *keep : C3dParameters();
  params.AddGroup("POINT", "3-D point parameters");
  params.AddGroup("ANALOG", "Analog data parameters");
  params.AddGroup("TRIAL", "Trial parameters");
  SetPointParameters(data, scale, rate, unit, &params);
  const std::vector<float> analog_scale = AnalogScales(data.analog, is_float);
  SetAnalogParameters(data.analog, analog_scale, rate, &params);
  // Clamped in double first: the start time may be anything finite.
  const auto first_frame = static_cast<std::uint32_t>(
      std::clamp(std::round(data.time_base().start_time_s() * rate) + 1.0, 1.0, 2147483647.0));
  const std::uint32_t last_frame = first_frame + static_cast<std::uint32_t>(frames) - 1;
  SetTrialParameters(first_frame, last_frame, &params);
  SetEventParameters(data.events, &params);
  if (has_rotations) {
    SetRotationParameters(*rotations, frames, &params);
  } else {
    params.RemoveGroup("ROTATION");
  }

  // Serialise once to learn the section size, then with the right DATA_STARTs (same size).
  std::string section = SerializeParameters(params, codec);
  const std::size_t data_start = 2 + section.size() / kBlock;
  params.Set(C3dParameter::Int16("POINT", "DATA_START", static_cast<std::int16_t>(data_start)));
  if (has_rotations) {
    const std::size_t point_bytes =
        frames * (4 * data.num_markers() + data.analog.num_channels() * spf) * (is_float ? 4 : 2);
    const std::size_t rotation_start = data_start + (point_bytes + kBlock - 1) / kBlock;
    if (rotation_start > 65535) {
      throw Error::Usage("the rotation data would start beyond block 65535 of the C3D file");
    }
    params.Set(Uint16Param("ROTATION", "DATA_START", static_cast<std::uint32_t>(rotation_start)));
  }
  section = SerializeParameters(params, codec);

  HeaderFields header;
  header.markers = data.num_markers();
  header.channels = data.analog.num_channels();
  header.samples_per_frame = spf;
  header.data_start = data_start;
  header.first_frame = first_frame;
  header.last_frame = last_frame;
  header.scale = scale;
  header.rate = rate;
  std::string out = SerializeHeader(header, data.events, codec);
  out += section;
  AppendData(data, spf, is_float, scale, units_per_m, analog_scale, codec, &out);
  if (has_rotations) AppendRotations(*rotations, units_per_m, codec, &out);
  return out;
}

void WriteC3d(const std::string& path, const MarkerTrajectories& data,
              const C3dWriteOptions& options, const C3dParameters* keep,
              const C3dRotations* rotations) {
  std::string content;
  try {
    content = SerializeC3d(data, options, keep, rotations);
  } catch (const Error& e) {
    throw e.WithFile(path);  // the file the data could not be written to
  }
  WriteFileAtomically(path, content);
}

}  // namespace kt
