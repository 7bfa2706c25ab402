// A tiny, independent C3D encoder for tests: builds files byte by byte from explicit header
// words, parameter records (in the order given, so groups may follow their parameters) and
// data values, for any processor type. It shares no code with the library's writer, so the
// reader is checked against an independent encoding of the format, and malformed files can
// be made by patching the bytes at the offsets it reports.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "kinetrace/core/io/c3d.h"

namespace kt::testing {

class C3dBuilder {
 public:
  explicit C3dBuilder(C3dProcessor processor = C3dProcessor::kIntel) : processor_(processor) {}

  // Header words (1-based). Word 1 (parameter block, key) and word 9 (DATA_START) are set by
  // Build() unless given here.
  void Word(int word, std::uint16_t value) { words_[word] = value; }
  void HeaderFloat(int word, float value) { floats_[word] = value; }
  // Header events: time, display byte, 4-char label.
  void HeaderEvent(float time, std::uint8_t flag, const std::string& label) {
    events_.push_back({time, flag, label});
  }

  void Group(int id, const std::string& name, const std::string& description = "",
             bool locked = false) {
    Record r;
    r.is_group = true;
    r.id = id;
    r.name = name;
    r.description = description;
    r.locked = locked;
    records_.push_back(r);
  }
  // Numeric parameters. `dims` empty = scalar (requires exactly one value).
  void Int16s(int group, const std::string& name, const std::vector<int>& values,
              std::vector<int> dims = {}) {
    Record r = Param(group, name, 2, values.size(), std::move(dims));
    for (int v : values) r.ints.push_back(v);
    records_.push_back(r);
  }
  void Floats(int group, const std::string& name, const std::vector<float>& values,
              std::vector<int> dims = {}) {
    Record r = Param(group, name, 4, values.size(), std::move(dims));
    r.floats = values;
    records_.push_back(r);
  }
  void Bytes(int group, const std::string& name, const std::vector<std::uint8_t>& values) {
    Record r = Param(group, name, 1, values.size(), {});
    r.raw = values;
    records_.push_back(r);
  }
  // CHAR [len, n] with each string blank-padded to len.
  void Strings(int group, const std::string& name, const std::vector<std::string>& values,
               int len) {
    Record r;
    r.id = group;
    r.name = name;
    r.type = -1;
    r.dims = {len, static_cast<int>(values.size())};
    for (const std::string& s : values) {
      std::string p = s.substr(0, static_cast<std::size_t>(len));
      p.resize(static_cast<std::size_t>(len), ' ');
      r.raw.insert(r.raw.end(), p.begin(), p.end());
    }
    records_.push_back(r);
  }
  void String(int group, const std::string& name, const std::string& value) {
    Record r;
    r.id = group;
    r.name = name;
    r.type = -1;
    r.dims = {static_cast<int>(value.size())};
    r.raw.assign(value.begin(), value.end());
    records_.push_back(r);
  }
  // The description of the last record.
  void Describe(const std::string& d) { records_.back().description = d; }
  void LockLast() { records_.back().locked = true; }

  // Data section values, in file order.
  void DataI16(int v) { data_.push_back({false, static_cast<double>(v)}); }
  void DataF32(float v) { data_.push_back({true, static_cast<double>(v)}); }
  // Zero bytes up to the next 512-byte block boundary of the file (a new data section).
  void DataPadToBlock() { data_.push_back({false, 0.0, true}); }

  std::string Build() {
    std::string params(4, '\0');
    params[0] = 1;
    params[1] = 0x50;
    params[3] = static_cast<char>(83 + ProcessorCode());
    offset_fields_.clear();
    value_offsets_.clear();
    pad_ends_.clear();
    for (std::size_t i = 0; i < records_.size(); ++i) {
      const Record& r = records_[i];
      const int n = static_cast<int>(r.name.size());
      params.push_back(static_cast<char>(r.locked ? -n : n));
      params.push_back(static_cast<char>(r.is_group ? -r.id : r.id));
      params += r.name;
      const std::size_t offset_pos = params.size();
      offset_fields_.push_back(512 + offset_pos);
      params.append(2, '\0');
      value_offsets_.push_back(0);
      if (!r.is_group) {
        params.push_back(static_cast<char>(r.type));
        params.push_back(static_cast<char>(r.dims.size()));
        for (int d : r.dims) params.push_back(static_cast<char>(d));
        value_offsets_.back() = 512 + params.size();
        for (int v : r.ints) AppendI16(&params, v);
        for (float v : r.floats) AppendF32(&params, v);
        params.append(r.raw.begin(), r.raw.end());
      }
      params.push_back(static_cast<char>(r.description.size()));
      params += r.description;
      const std::size_t offset = i + 1 == records_.size() ? 0 : params.size() - offset_pos;
      PutI16(&params, offset_pos, static_cast<int>(offset));
    }
    const std::size_t blocks = (params.size() + 511) / 512;
    params.resize(blocks * 512, '\0');
    params[2] = static_cast<char>(blocks);
    data_start_block_ = 2 + blocks;

    std::string header(512, '\0');
    header[0] = 2;
    header[1] = 0x50;
    PutU16(&header, 16, static_cast<std::uint16_t>(data_start_block_));
    for (const auto& [w, v] : words_) PutU16(&header, 2 * (w - 1), v);
    for (const auto& [w, v] : floats_) PutF32(&header, 2 * (w - 1), v);
    if (!events_.empty()) {
      PutU16(&header, 298, 12345);
      PutU16(&header, 300, static_cast<std::uint16_t>(events_.size()));
      for (std::size_t i = 0; i < events_.size(); ++i) {
        PutF32(&header, 304 + 4 * i, events_[i].time);
        header[376 + i] = static_cast<char>(events_[i].flag);
        std::string l = events_[i].label;
        l.resize(4, ' ');
        std::memcpy(&header[396 + 4 * i], l.data(), 4);
      }
    }
    std::string out = header + params;
    data_offset_ = out.size();
    for (const Value& v : data_) {
      if (v.pad) {
        out.resize((out.size() + 511) / 512 * 512, '\0');
        pad_ends_.push_back(out.size());
      } else if (v.is_float) {
        AppendF32(&out, static_cast<float>(v.value));
      } else {
        AppendI16(&out, static_cast<int>(v.value));
      }
    }
    return out;
  }

  // After Build(): byte offset of record i's next-record offset field, of the data section,
  // and the 1-based DATA_START block.
  std::size_t offset_field(std::size_t record) const { return offset_fields_.at(record); }
  // After Build(): byte offset of the first value of parameter record i, and the 1-based
  // block that starts after the k-th DataPadToBlock().
  std::size_t value_offset(std::size_t record) const { return value_offsets_.at(record); }
  std::size_t block_after_pad(std::size_t k) const { return pad_ends_.at(k) / 512 + 1; }
  // The number of records added so far (the index the next one will get).
  std::size_t record_count() const { return records_.size(); }
  std::size_t data_offset() const { return data_offset_; }
  std::size_t data_start_block() const { return data_start_block_; }

  // Encoders in this builder's byte order, for patching built files.
  void PutU16(std::string* s, std::size_t pos, std::uint16_t v) const {
    if (processor_ == C3dProcessor::kMips) {
      (*s)[pos] = static_cast<char>(v >> 8);
      (*s)[pos + 1] = static_cast<char>(v & 0xFF);
    } else {
      (*s)[pos] = static_cast<char>(v & 0xFF);
      (*s)[pos + 1] = static_cast<char>(v >> 8);
    }
  }
  void PutI16(std::string* s, std::size_t pos, int v) const {
    PutU16(s, pos, static_cast<std::uint16_t>(static_cast<std::int16_t>(v)));
  }
  void PutF32(std::string* s, std::size_t pos, float v) const {
    std::uint32_t bits;
    std::memcpy(&bits, &v, 4);
    unsigned char b[4];
    if (processor_ == C3dProcessor::kDec) {
      // DEC F-float: IEEE exponent + 2 (bias 128, 0.1f mantissa), 16-bit words swapped.
      // Valid for zero and normal floats below 2^126, all these tests use.
      if (v != 0.0f) bits += 2u << 23;
      b[0] = static_cast<unsigned char>(bits >> 16);
      b[1] = static_cast<unsigned char>(bits >> 24);
      b[2] = static_cast<unsigned char>(bits);
      b[3] = static_cast<unsigned char>(bits >> 8);
    } else if (processor_ == C3dProcessor::kMips) {
      for (int k = 0; k < 4; ++k) b[k] = static_cast<unsigned char>(bits >> (24 - 8 * k));
    } else {
      for (int k = 0; k < 4; ++k) b[k] = static_cast<unsigned char>(bits >> (8 * k));
    }
    std::memcpy(&(*s)[pos], b, 4);
  }

 private:
  struct Record {
    bool is_group = false;
    int id = 0;
    std::string name;
    std::string description;
    bool locked = false;
    int type = 0;
    std::vector<int> dims;
    std::vector<int> ints;
    std::vector<float> floats;
    std::vector<std::uint8_t> raw;
  };
  struct Value {
    bool is_float;
    double value;
    bool pad = false;
  };
  struct HeaderEventRecord {
    float time;
    std::uint8_t flag;
    std::string label;
  };

  static Record Param(int group, const std::string& name, int type, std::size_t n,
                      std::vector<int> dims) {
    Record r;
    r.id = group;
    r.name = name;
    r.type = type;
    r.dims = dims.empty() && n != 1 ? std::vector<int>{static_cast<int>(n)} : std::move(dims);
    return r;
  }
  int ProcessorCode() const {
    return processor_ == C3dProcessor::kIntel ? 1 : processor_ == C3dProcessor::kDec ? 2 : 3;
  }
  void AppendI16(std::string* s, int v) const {
    s->append(2, '\0');
    PutI16(s, s->size() - 2, v);
  }
  void AppendF32(std::string* s, float v) const {
    s->append(4, '\0');
    PutF32(s, s->size() - 4, v);
  }

  C3dProcessor processor_;
  std::map<int, std::uint16_t> words_;
  std::map<int, float> floats_;
  std::vector<HeaderEventRecord> events_;
  std::vector<Record> records_;
  std::vector<Value> data_;
  std::vector<std::size_t> offset_fields_;
  std::vector<std::size_t> value_offsets_;
  std::vector<std::size_t> pad_ends_;
  std::size_t data_offset_ = 0;
  std::size_t data_start_block_ = 0;
};

// A minimal valid Intel file: `points` points (labels P1..), `frames` frames, int16 storage
// with POINT:SCALE `scale` (> 0) or float storage (< 0), 50 Hz, every W4 = `w4`, coordinates
// (f, m, 1) × steps. Returns the builder (Build() not called yet, so tests can change it).
inline C3dBuilder MinimalC3d(int points, int frames, float scale, int w4 = 0,
                             C3dProcessor processor = C3dProcessor::kIntel) {
  C3dBuilder b(processor);
  b.Word(2, static_cast<std::uint16_t>(points));
  b.Word(4, 1);
  b.Word(5, static_cast<std::uint16_t>(frames));
  b.HeaderFloat(7, scale);
  b.HeaderFloat(11, 50.0f);
  b.Group(1, "POINT", "3-D point parameters");
  b.Int16s(1, "USED", {points});
  b.Int16s(1, "FRAMES", {frames});
  b.Floats(1, "SCALE", {scale});
  b.Floats(1, "RATE", {50.0f});
  b.String(1, "UNITS", "mm");
  std::vector<std::string> labels;
  for (int m = 0; m < points; ++m) labels.push_back("P" + std::to_string(m + 1));
  b.Strings(1, "LABELS", labels, 4);
  for (int f = 0; f < frames; ++f) {
    for (int m = 0; m < points; ++m) {
      if (scale < 0) {
        b.DataF32(static_cast<float>(f));
        b.DataF32(static_cast<float>(m));
        b.DataF32(1.0f);
        b.DataF32(static_cast<float>(w4));
      } else {
        b.DataI16(f);
        b.DataI16(m);
        b.DataI16(1);
        b.DataI16(w4);
      }
    }
  }
  return b;
}

// One rotation sample as C3D stores it: a 4×4 matrix (row-major here, for readability; the
// file holds it column by column) and the reliability.
struct RotationSample {
  float m[4][4];
  float reliability;
};

// Appends a sample in C3D order: column 0 top to bottom, column 1, ..., then the reliability.
inline void AddRotationSample(C3dBuilder* b, const RotationSample& s) {
  for (int col = 0; col < 4; ++col) {
    for (int row = 0; row < 4; ++row) b->DataF32(s.m[row][col]);
  }
  b->DataF32(s.reliability);
}

// The ROTATION group (id 5) as Theia/Visual3D write it: USED, RATIO, RATE, FRAMES, LABELS,
// DESCRIPTIONS and DATA_START (0 here; patch the returned record's value after Build() with
// PutU16(&bytes, b.value_offset(record), block)). Returns the DATA_START record index.
inline std::size_t AddRotationGroup(C3dBuilder* b, int used, int ratio, float rate, int frames,
                                    const std::vector<std::string>& labels) {
  b->Group(5, "ROTATION", "rotation parameters");
  b->Int16s(5, "USED", {used});
  b->Int16s(5, "RATIO", {ratio});
  b->Floats(5, "RATE", {rate});
  b->Int16s(5, "FRAMES", {frames});
  b->Strings(5, "LABELS", labels, 8);
  std::vector<std::string> descriptions;
  for (const std::string& l : labels) descriptions.push_back(l + " pose");
  b->Strings(5, "DESCRIPTIONS", descriptions, 16);
  const std::size_t record = b->record_count();
  b->Int16s(5, "DATA_START", {0});
  return record;
}

// Known rotation sample `sample` (0-based over frames × ratio) of rotation `rotation` (0 or 1):
// rotation 0 turns 90° about z, rotation 1 90° about x (neither matrix is symmetric, so a
// transposed read is caught), translation (100·rotation + 10·sample + 0.5, −20.5, 7.25 +
// sample) in file units, reliability 0.25·sample. Sample 3 of rotation 1 is invalid
// (reliability −1; matrix NaN, or 0 when `ieee` is false — DEC floats have no NaN); with
// `ieee`, sample 2 of rotation 0 has reliability 2 but a NaN element (invalid too).
inline RotationSample KnownRotationSample(int sample, int rotation, bool ieee) {
  RotationSample s{};
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float r0[3][3] = {{0, -1, 0}, {1, 0, 0}, {0, 0, 1}};
  const float r1[3][3] = {{1, 0, 0}, {0, 0, -1}, {0, 1, 0}};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) s.m[i][j] = rotation == 0 ? r0[i][j] : r1[i][j];
  }
  s.m[0][3] = 100.0f * static_cast<float>(rotation) + 10.0f * static_cast<float>(sample) + 0.5f;
  s.m[1][3] = -20.5f;
  s.m[2][3] = 7.25f + static_cast<float>(sample);
  s.m[3][3] = 1.0f;
  s.reliability = 0.25f * static_cast<float>(sample);
  if (sample == 3 && rotation == 1) {
    for (auto& row : s.m) {
      for (float& v : row) v = ieee ? nan : 0.0f;
    }
    s.reliability = -1.0f;
  }
  if (ieee && sample == 2 && rotation == 0) {
    s.m[1][1] = nan;
    s.reliability = 2.0f;
  }
  return s;
}

// A file built byte by byte with `points` points (POINT:SCALE `scale`: > 0 int16, < 0 float;
// coordinates (f, m, 1) × steps, W4 0), one analog channel when `analog` (2 samples per frame,
// value f), `frames` frames at 50 Hz in mm, and the ROTATION group (labels "PELVIS",
// "THIGH") with `ratio` samples per frame of KnownRotationSample in a data section of its
// own after the point/analog data.
struct RotationC3d {
  std::string bytes;
  C3dBuilder builder;
  std::size_t data_start_record = 0;  // ROTATION:DATA_START; USED is record − 6, RATIO − 5
  std::size_t rotation_data = 0;      // byte offset of the first rotation sample
};

inline RotationC3d BuildRotationC3d(C3dProcessor processor, int points, float scale, int frames,
                                    int ratio, bool analog = false) {
  const bool ieee = processor != C3dProcessor::kDec;
  RotationC3d out{std::string(), C3dBuilder(processor)};
  C3dBuilder& b = out.builder;
  b.Word(2, static_cast<std::uint16_t>(points));
  b.Word(3, analog ? 2 : 0);
  b.Word(4, 1);
  b.Word(5, static_cast<std::uint16_t>(frames));
  b.HeaderFloat(7, scale);
  b.Word(10, analog ? 2 : 0);
  b.HeaderFloat(11, 50.0f);
  b.Group(1, "POINT", "3-D point parameters");
  b.Int16s(1, "USED", {points});
  b.Int16s(1, "FRAMES", {frames});
  b.Floats(1, "SCALE", {scale});
  b.Floats(1, "RATE", {50.0f});
  b.String(1, "UNITS", "mm");
  std::vector<std::string> labels;
  for (int m = 0; m < points; ++m) labels.push_back("P" + std::to_string(m + 1));
  if (points > 0) b.Strings(1, "LABELS", labels, 4);
  b.Group(2, "ANALOG", "analog parameters");
  b.Int16s(2, "USED", {analog ? 1 : 0});
  if (analog) {
    b.Floats(2, "RATE", {100.0f});
    b.Strings(2, "LABELS", {"FZ"}, 4);
  }
  out.data_start_record = AddRotationGroup(&b, 2, ratio, 50.0f * static_cast<float>(ratio), frames,
                                           {"PELVIS", "THIGH"});
  for (int f = 0; f < frames; ++f) {
    for (int m = 0; m < points; ++m) {
      if (scale < 0) {
        b.DataF32(static_cast<float>(f));
        b.DataF32(static_cast<float>(m));
        b.DataF32(1.0f);
        b.DataF32(0.0f);
      } else {
        b.DataI16(f);
        b.DataI16(m);
        b.DataI16(1);
        b.DataI16(0);
      }
    }
    for (int k = 0; analog && k < 2; ++k) {
      if (scale < 0) {
        b.DataF32(static_cast<float>(f));
      } else {
        b.DataI16(f);
      }
    }
  }
  b.DataPadToBlock();
  for (int s = 0; s < frames * ratio; ++s) {
    for (int r = 0; r < 2; ++r) AddRotationSample(&b, KnownRotationSample(s, r, ieee));
  }
  out.bytes = b.Build();
  out.rotation_data = (b.block_after_pad(0) - 1) * 512;
  b.PutU16(&out.bytes, b.value_offset(out.data_start_record),
           static_cast<std::uint16_t>(b.block_after_pad(0)));
  return out;
}

}  // namespace kt::testing
