// A tiny, independent C3D encoder for tests: builds files byte by byte from explicit header
// words, parameter records (in the order given, so groups may follow their parameters) and
// data values, for any processor type. It shares no code with the library's writer, so the
// reader is checked against an independent encoding of the format, and malformed files can
// be made by patching the bytes at the offsets it reports.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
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

  std::string Build() {
    std::string params(4, '\0');
    params[0] = 1;
    params[1] = 0x50;
    params[3] = static_cast<char>(83 + ProcessorCode());
    offset_fields_.clear();
    for (std::size_t i = 0; i < records_.size(); ++i) {
      const Record& r = records_[i];
      const int n = static_cast<int>(r.name.size());
      params.push_back(static_cast<char>(r.locked ? -n : n));
      params.push_back(static_cast<char>(r.is_group ? -r.id : r.id));
      params += r.name;
      const std::size_t offset_pos = params.size();
      offset_fields_.push_back(512 + offset_pos);
      params.append(2, '\0');
      if (!r.is_group) {
        params.push_back(static_cast<char>(r.type));
        params.push_back(static_cast<char>(r.dims.size()));
        for (int d : r.dims) params.push_back(static_cast<char>(d));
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
      if (v.is_float) {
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

}  // namespace kt::testing
