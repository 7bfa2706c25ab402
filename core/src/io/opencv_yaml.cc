#include "kinetrace/core/io/opencv_yaml.h"

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/rotation.h"
#include "translation_unit.h"

#include <charconv>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <set>
#include <utility>
#include <vector>

namespace kt {
namespace {

// ---------------------------------------------------------------------------------------------
// A parsed YAML node of the FileStorage subset.
struct YamlNode {
  enum class Kind { kScalar, kSequence, kMapping };
  Kind kind = Kind::kScalar;
  std::string tag;     // "!!opencv-matrix", … ; empty when untagged
  std::string scalar;  // kScalar: the text (unquoted)
  bool quoted = false;
  std::vector<YamlNode> items;  // kSequence
  // kMapping: keys[i] ↦ values[i] (parallel vectors: YamlNode is incomplete here).
  std::vector<std::string> keys;
  std::vector<YamlNode> values;
  std::int64_t line = 0;  // 1-based line where it starts

  const YamlNode* Find(std::string_view key) const {
    for (std::size_t i = 0; i < keys.size(); ++i) {
      if (keys[i] == key) return &values[i];
    }
    return nullptr;
  }
};

constexpr int kMaxDepth = 64;
constexpr std::size_t kMaxNodes = 1000000;

class YamlParser {
 public:
  YamlParser(std::string_view text, const std::string& file) : text_(text), file_(file) {}

  YamlNode ParseDocument() {
    // The directive line.
    if (text_.substr(0, 5) != "%YAML") Fail("expected the \"%YAML:1.0\" directive");
    SkipRestOfLineRaw();
    int indent = NextContentLine();
    if (indent == 0 && Rest().substr(0, 3) == "---" && IsLineEndOrSpace(3)) {
      pos_ += 3;
      ExpectLineEnd();
      indent = NextContentLine();
    }
    YamlNode root;
    root.kind = YamlNode::Kind::kMapping;
    root.line = line_;
    if (indent < 0 || AtDocumentEnd()) return root;
    if (indent != 0) Fail("the top-level mapping must start in column 1");
    root = ParseBlock(0, 0);
    indent = NextContentLine();
    if (indent >= 0 && !AtDocumentEnd()) Fail("unexpected content after the top-level mapping");
    return root;
  }

 private:
  [[noreturn]] void Fail(const std::string& message) const {
    throw Error::BadInputAtLine(file_, line_, "malformed YAML: " + message);
  }

  std::string_view Rest() const { return text_.substr(pos_); }
  bool AtEnd() const { return pos_ >= text_.size(); }
  char Peek(std::size_t ahead = 0) const {
    return pos_ + ahead < text_.size() ? text_[pos_ + ahead] : '\0';
  }
  bool IsLineEndOrSpace(std::size_t ahead) const {
    const char c = Peek(ahead);
    return pos_ + ahead >= text_.size() || c == ' ' || c == '\n' || c == '\r' || c == '\t';
  }
  bool AtDocumentEnd() const {
    return pos_ == line_start_ && Rest().substr(0, 3) == "..." && IsLineEndOrSpace(3);
  }

  // Back to the start of the current content line, so that the enclosing block's
  // NextContentLine() sees it again.
  void RewindLine() { pos_ = line_start_; }

  void CountNode() {
    if (++nodes_ > kMaxNodes) Fail("too many values");
  }

  void SkipRestOfLineRaw() {
    while (!AtEnd() && text_[pos_] != '\n') ++pos_;
    if (!AtEnd()) {
      ++pos_;
      ++line_;
    }
  }

  void SkipSpaces() {
    while (!AtEnd() && text_[pos_] == ' ') ++pos_;
  }

  // After a value: only blanks, an optional comment, then the end of the line.
  void ExpectLineEnd() {
    while (!AtEnd() && (text_[pos_] == ' ' || text_[pos_] == '\t')) ++pos_;
    if (AtEnd()) return;
    if (text_[pos_] == '#' || text_[pos_] == '\n' || text_[pos_] == '\r') {
      SkipRestOfLineRaw();
      return;
    }
    Fail(std::string("unexpected '") + text_[pos_] + "' after the value");
  }

  // Moves to the first non-blank, non-comment line and returns its indentation (the cursor is
  // left on its first non-space character), or −1 at the end of the text. The cursor must be at
  // the start of a line.
  int NextContentLine() {
    while (!AtEnd()) {
      const std::size_t start = pos_;
      int indent = 0;
      while (!AtEnd() && text_[pos_] == ' ') {
        ++pos_;
        ++indent;
      }
      if (AtEnd()) return -1;
      const char c = text_[pos_];
      if (c == '\n' || c == '\r' || c == '#') {
        SkipRestOfLineRaw();
        continue;
      }
      if (c == '\t') Fail("tabs are not allowed in indentation");
      line_start_ = start;
      return indent;
    }
    return -1;
  }

  int Column() const { return static_cast<int>(pos_ - line_start_); }

  // Parses the block node that starts at the cursor (column `indent`).
  YamlNode ParseBlock(int indent, int depth) {
    if (depth > kMaxDepth) Fail("nesting too deep");
    if (Peek() == '-' && IsLineEndOrSpace(1)) return ParseBlockSequence(indent, depth);
    return ParseBlockMapping(indent, depth);
  }

  YamlNode ParseBlockSequence(int indent, int depth) {
    YamlNode node;
    node.kind = YamlNode::Kind::kSequence;
    node.line = line_;
    CountNode();
    while (true) {
      ++pos_;  // '-'
      SkipSpaces();
      node.items.push_back(ParseValueAfterIndicator(indent, depth, /*in_sequence=*/true));
      const int next = NextContentLine();
      if (next < 0) break;
      if (AtDocumentEnd() || next < indent) {
        RewindLine();
        break;
      }
      if (next > indent) Fail("bad indentation in a sequence");
      if (!(Peek() == '-' && IsLineEndOrSpace(1))) {  // a mapping key at the same level
        RewindLine();
        break;
      }
    }
    return node;
  }

  YamlNode ParseBlockMapping(int indent, int depth) {
    YamlNode node;
    node.kind = YamlNode::Kind::kMapping;
    node.line = line_;
    CountNode();
    std::set<std::string> keys;
    while (true) {
      std::string key = ParseKey();
      if (!keys.insert(key).second) Fail("duplicate key '" + key + "'");
      YamlNode value = ParseValueAfterIndicator(indent, depth, /*in_sequence=*/false);
      node.keys.push_back(std::move(key));
      node.values.push_back(std::move(value));
      const int next = NextContentLine();
      if (next < 0) break;
      if (AtDocumentEnd() || next < indent) {
        RewindLine();
        break;
      }
      if (next > indent) Fail("bad indentation in a mapping");
      if (Peek() == '-' && IsLineEndOrSpace(1)) Fail("a sequence item where a key was expected");
    }
    return node;
  }

  // A mapping key followed by ':' and a blank (or the end of the line).
  std::string ParseKey() {
    std::string key;
    if (Peek() == '"' || Peek() == '\'') {
      key = ParseQuoted();
    } else {
      const std::size_t start = pos_;
      while (!AtEnd()) {
        const char c = text_[pos_];
        if (c == '\n' || c == '\r' || c == '#') break;
        if (c == ':' && IsLineEndOrSpace(1)) break;
        if (c == '[' || c == ']' || c == '{' || c == '}' || c == ',' || c == '&' || c == '*' ||
            c == '!' || c == '|' || c == '>' || c == '%' || c == '@' || c == '`') {
          Fail(std::string("unexpected '") + c + "' in a key");
        }
        ++pos_;
      }
      key = Trim(text_.substr(start, pos_ - start));
    }
    if (key.empty()) Fail("empty key");
    if (!(Peek() == ':' && IsLineEndOrSpace(1))) Fail("expected ':' after key '" + key + "'");
    ++pos_;
    SkipSpaces();
    return key;
  }

  // The value after "key:" or "-" at block level `indent` (the cursor past the indicator and
  // blanks). May continue on the next lines (nested blocks, multi-line flow collections).
  YamlNode ParseValueAfterIndicator(int indent, int depth, bool in_sequence) {
    std::string tag;
    const std::int64_t line = line_;
    if (Peek() == '!') {
      const std::size_t start = pos_;
      while (!AtEnd() && !IsLineEndOrSpace(0)) ++pos_;
      tag = std::string(text_.substr(start, pos_ - start));
      if (tag.size() < 3 || tag.substr(0, 2) != "!!") Fail("unsupported tag '" + tag + "'");
      SkipSpaces();
    }
    if (Peek() == '&' || Peek() == '*') Fail("anchors and aliases are not supported");
    if (Peek() == '|' || Peek() == '>') Fail("block scalars are not supported");
    if (AtEnd() || Peek() == '\n' || Peek() == '\r' || Peek() == '#') {
      // A nested block on the following lines, or an empty value.
      SkipRestOfLineRaw();
      const std::size_t save_pos = pos_;
      const std::int64_t save_line = line_;
      const int next = NextContentLine();
      const bool nested_sequence = next >= 0 && Peek() == '-' && IsLineEndOrSpace(1);
      if (next > indent || (!in_sequence && next == indent && nested_sequence)) {
        YamlNode child = ParseBlock(next, depth + 1);
        child.tag = tag;
        return child;
      }
      pos_ = save_pos;
      line_ = save_line;
      YamlNode empty;
      empty.line = line;
      empty.tag = tag;
      return empty;
    }
    if (in_sequence && LooksLikeKey()) {
      // "- key: value" — a mapping whose keys are aligned with this first key.
      const int column = Column();
      YamlNode child = ParseBlockMapping(column, depth + 1);
      child.tag = tag;
      return child;
    }
    YamlNode value;
    if (Peek() == '[' || Peek() == '{') {
      value = ParseFlow(depth + 1);
    } else if (Peek() == '"' || Peek() == '\'') {
      value.line = line_;
      value.scalar = ParseQuoted();
      value.quoted = true;
    } else {
      value.line = line_;
      value.scalar = ParsePlainScalar(/*in_flow=*/false);
    }
    value.tag = tag;
    ExpectLineEnd();
    return value;
  }

  bool LooksLikeKey() const {
    if (Peek() == '[' || Peek() == '{' || Peek() == '"' || Peek() == '\'') return false;
    for (std::size_t i = pos_; i < text_.size(); ++i) {
      const char c = text_[i];
      if (c == '\n' || c == '\r' || c == '#') return false;
      if (c == ':' && (i + 1 >= text_.size() || text_[i + 1] == ' ' || text_[i + 1] == '\n' ||
                       text_[i + 1] == '\r')) {
        return true;
      }
    }
    return false;
  }

  static std::string Trim(std::string_view s) {
    std::size_t b = 0, e = s.size();
    while (b < e && (s[b] == ' ' || s[b] == '\t')) ++b;
    while (e > b && (s[e - 1] == ' ' || s[e - 1] == '\t' || s[e - 1] == '\r')) --e;
    return std::string(s.substr(b, e - b));
  }

  std::string ParsePlainScalar(bool in_flow) {
    const std::size_t start = pos_;
    while (!AtEnd()) {
      const char c = text_[pos_];
      if (c == '\n' || c == '\r') break;
      if (c == '#' && pos_ > start && (text_[pos_ - 1] == ' ' || text_[pos_ - 1] == '\t')) break;
      if (in_flow && (c == ',' || c == ']' || c == '}')) break;
      if (in_flow && (c == '[' || c == '{')) Fail(std::string("unexpected '") + c + "'");
      if (in_flow && c == ':' && IsLineEndOrSpace(1)) break;
      if (!in_flow && c == ':' && IsLineEndOrSpace(1)) Fail("unexpected ': ' in a value");
      ++pos_;
    }
    std::string s = Trim(text_.substr(start, pos_ - start));
    if (s.empty()) Fail("empty value");
    return s;
  }

  std::string ParseQuoted() {
    const char quote = text_[pos_++];
    std::string out;
    while (true) {
      if (AtEnd() || text_[pos_] == '\n' || text_[pos_] == '\r') {
        Fail("unterminated quoted string (multi-line strings are not supported)");
      }
      const char c = text_[pos_++];
      if (quote == '\'') {
        if (c == '\'') {
          if (Peek() == '\'') {
            out += '\'';
            ++pos_;
            continue;
          }
          return out;
        }
        out += c;
        continue;
      }
      if (c == '"') return out;
      if (c != '\\') {
        out += c;
        continue;
      }
      if (AtEnd()) Fail("unterminated escape");
      const char e = text_[pos_++];
      switch (e) {
        case '"':
          out += '"';
          break;
        case '\\':
          out += '\\';
          break;
        case '/':
          out += '/';
          break;
        case 'n':
          out += '\n';
          break;
        case 't':
          out += '\t';
          break;
        case 'r':
          out += '\r';
          break;
        case '0':
          out += '\0';
          break;
        default:
          Fail(std::string("unsupported escape '\\") + e + "'");
      }
    }
  }

  // Blanks, line breaks and comments inside a flow collection.
  void SkipFlowSpace() {
    while (!AtEnd()) {
      const char c = text_[pos_];
      if (c == ' ' || c == '\t' || c == '\r') {
        ++pos_;
      } else if (c == '\n') {
        ++pos_;
        ++line_;
      } else if (c == '#') {
        while (!AtEnd() && text_[pos_] != '\n') ++pos_;
      } else {
        break;
      }
    }
  }

  YamlNode ParseFlowItem(int depth) {
    SkipFlowSpace();
    if (Peek() == '[' || Peek() == '{') return ParseFlow(depth + 1);
    YamlNode v;
    v.line = line_;
    CountNode();
    if (Peek() == '"' || Peek() == '\'') {
      v.scalar = ParseQuoted();
      v.quoted = true;
    } else {
      if (AtEnd()) Fail("unterminated flow collection");
      if (Peek() == '!' || Peek() == '&' || Peek() == '*') {
        Fail("tags, anchors and aliases are not supported inside flow collections");
      }
      v.scalar = ParsePlainScalar(/*in_flow=*/true);
    }
    return v;
  }

  YamlNode ParseFlow(int depth) {
    if (depth > kMaxDepth) Fail("nesting too deep");
    YamlNode node;
    node.line = line_;
    CountNode();
    const char open = text_[pos_++];
    const char close = open == '[' ? ']' : '}';
    node.kind = open == '[' ? YamlNode::Kind::kSequence : YamlNode::Kind::kMapping;
    SkipFlowSpace();
    if (Peek() == close) {
      ++pos_;
      return node;
    }
    while (true) {
      if (open == '[') {
        node.items.push_back(ParseFlowItem(depth));
      } else {
        SkipFlowSpace();
        YamlNode key = ParseFlowItem(depth);
        if (key.kind != YamlNode::Kind::kScalar) Fail("flow mapping keys must be scalars");
        SkipFlowSpace();
        if (Peek() != ':') Fail("expected ':' in a flow mapping");
        ++pos_;
        node.keys.push_back(key.scalar);
        node.values.push_back(ParseFlowItem(depth));
      }
      SkipFlowSpace();
      if (AtEnd()) Fail("unterminated flow collection");
      if (Peek() == ',') {
        ++pos_;
        continue;
      }
      if (Peek() == close) {
        ++pos_;
        return node;
      }
      Fail(std::string("expected ',' or '") + close + "' in a flow collection");
    }
  }

  std::string_view text_;
  const std::string& file_;
  std::size_t pos_ = 0;
  std::size_t line_start_ = 0;
  std::size_t nodes_ = 0;
  std::int64_t line_ = 1;
};

// ---------------------------------------------------------------------------------------------
// Typed access.

[[noreturn]] void FailAt(const std::string& file, const YamlNode& node, const std::string& msg) {
  throw Error::BadInputAtLine(file, node.line, msg);
}

double ToNumber(const std::string& file, const YamlNode& node, const std::string& what) {
  if (node.kind != YamlNode::Kind::kScalar || node.quoted)
    FailAt(file, node, what + " must be a number");
  std::string_view s = node.scalar;
  if (s == ".Inf" || s == ".inf" || s == "+.Inf") return std::numeric_limits<double>::infinity();
  if (s == "-.Inf" || s == "-.inf") return -std::numeric_limits<double>::infinity();
  if (s == ".Nan" || s == ".NaN" || s == ".nan") return std::numeric_limits<double>::quiet_NaN();
  if (!s.empty() && s[0] == '+') s.remove_prefix(1);
  double v = 0.0;
  const auto result = std::from_chars(s.data(), s.data() + s.size(), v);
  if (s.empty() || result.ec != std::errc() || result.ptr != s.data() + s.size()) {
    FailAt(file, node, what + " must be a number, got '" + node.scalar + "'");
  }
  return v;
}

int ToInt(const std::string& file, const YamlNode& node, const std::string& what, int lo, int hi) {
  const double v = ToNumber(file, node, what);
  if (!(v >= lo && v <= hi) || v != std::floor(v)) {
    FailAt(file, node,
           what + " must be a whole number in [" + std::to_string(lo) + ", " + std::to_string(hi) +
               "], got '" + node.scalar + "'");
  }
  return static_cast<int>(v);
}

// An !!opencv-matrix: rows, cols, dt and rows·cols data values.
struct Matrix {
  int rows = 0;
  int cols = 0;
  std::vector<double> data;
};

Matrix ToMatrix(const std::string& file, const YamlNode& node, const std::string& what) {
  if (node.kind != YamlNode::Kind::kMapping || node.tag != "!!opencv-matrix") {
    FailAt(file, node, what + " must be an !!opencv-matrix");
  }
  const YamlNode* rows = node.Find("rows");
  const YamlNode* cols = node.Find("cols");
  const YamlNode* dt = node.Find("dt");
  const YamlNode* data = node.Find("data");
  if (!rows || !cols || !dt || !data) FailAt(file, node, what + " needs rows, cols, dt and data");
  Matrix m;
  m.rows = ToInt(file, *rows, what + " rows", 1, 16);
  m.cols = ToInt(file, *cols, what + " cols", 1, 16);
  if (dt->kind != YamlNode::Kind::kScalar ||
      (dt->scalar != "d" && dt->scalar != "f" && dt->scalar != "i" && dt->scalar != "s" &&
       dt->scalar != "w" && dt->scalar != "u" && dt->scalar != "c")) {
    FailAt(file, *dt, what + " dt must be a single-channel numeric type (d, f, i, s, w, u, c)");
  }
  if (data->kind != YamlNode::Kind::kSequence) FailAt(file, *data, what + " data must be a list");
  const std::size_t n = static_cast<std::size_t>(m.rows) * static_cast<std::size_t>(m.cols);
  if (data->items.size() != n) {
    FailAt(file, *data,
           what + " has " + std::to_string(data->items.size()) +
               " data values, rows × cols = " + std::to_string(n));
  }
  m.data.reserve(n);
  for (const YamlNode& item : data->items) {
    const double v = ToNumber(file, item, what + " data");
    if (!std::isfinite(v)) FailAt(file, item, what + " data must be finite");
    m.data.push_back(v);
  }
  return m;
}

// A 3-vector from a 3×1 or 1×3 matrix.
Eigen::Vector3d ToVector3(const std::string& file, const YamlNode& node, const std::string& what) {
  const Matrix m = ToMatrix(file, node, what);
  if (m.data.size() != 3 || (m.rows != 1 && m.cols != 1)) {
    FailAt(file, node, what + " must be 3×1 or 1×3");
  }
  return {m.data[0], m.data[1], m.data[2]};
}

std::string Number(double v) {
  char buf[64];
  const auto result = std::to_chars(buf, buf + sizeof(buf), v);
  return std::string(buf, result.ptr);
}

std::string QuotedString(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (c == '\n') {
      out += "\\n";
    } else if (c == '\t') {
      out += "\\t";
    } else if (c == '\r') {
      out += "\\r";
    } else if (c == '\0') {
      out += "\\0";
    } else {
      out += c;
    }
  }
  return out + "\"";
}

void WriteMatrix(std::string* out, const std::string& key, int rows, int cols,
                 const std::vector<double>& data) {
  *out += key + ": !!opencv-matrix\n   rows: " + std::to_string(rows) +
          "\n   cols: " + std::to_string(cols) + "\n   dt: d\n   data: [ ";
  for (std::size_t i = 0; i < data.size(); ++i) {
    if (i) *out += (i % 4 == 0) ? ",\n       " : ", ";
    *out += Number(data[i]);
  }
  *out += " ]\n";
}

// The optional pose (rvec or R, with tvec or T in length_unit) of `root` into *R_out, *t_out.
void ParseCameraPose(const YamlNode& root, const std::string& file_name,
                     std::optional<LengthUnit> assume_unit, Eigen::Matrix3d* R_out,
                     Eigen::Vector3d* t_out) {
  Eigen::Matrix3d& R = *R_out;
  Eigen::Vector3d& t = *t_out;
  const YamlNode* rvec = root.Find("rvec");
  const YamlNode* rmat = root.Find("R");
  const YamlNode* tvec = root.Find("tvec");
  const YamlNode* tmat = root.Find("T");
  if (rvec && rmat) throw Error::BadInput(file_name, "both rvec and R are given");
  if (tvec && tmat) throw Error::BadInput(file_name, "both tvec and T are given");
  if ((rvec || rmat) != (tvec || tmat)) {
    throw Error::BadInput(file_name,
                          "a pose needs both a rotation (rvec or R) and a translation "
                          "(tvec or T)");
  }
  if (rvec) R = RotationFromRodrigues(ToVector3(file_name, *rvec, "rvec"));
  if (rmat) {
    const Matrix m = ToMatrix(file_name, *rmat, "R");
    if (m.rows != 3 || m.cols != 3) FailAt(file_name, *rmat, "R must be 3×3");
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) R(i, j) = m.data[static_cast<std::size_t>(3 * i + j)];
    }
    if (!IsRotationMatrix(R, 1e-6)) {
      FailAt(file_name, *rmat, "R is not a rotation matrix (orthonormal, det +1)");
    }
  }
  if (tvec || tmat) {
    std::optional<LengthUnit> file_unit;
    if (const YamlNode* u = root.Find("length_unit")) {
      LengthUnit unit;
      if (u->kind != YamlNode::Kind::kScalar || !ParseLengthUnit(u->scalar, &unit)) {
        FailAt(file_name, *u, "length_unit must be \"m\", \"cm\" or \"mm\"");
      }
      file_unit = unit;
    }
    const std::optional<LengthUnit> unit =
        io_detail::ResolveTranslationUnit(file_name, file_unit, assume_unit, "length_unit");
    t = ToVector3(file_name, tvec ? *tvec : *tmat, tvec ? "tvec" : "T") * MetresPer(*unit);
  }
}

}  // namespace

Camera ParseOpenCvYamlCamera(std::string_view text, const std::string& file_name,
                             std::optional<LengthUnit> assume_unit) {
  YamlParser parser(text, file_name);
  const YamlNode root = parser.ParseDocument();
  if (root.kind != YamlNode::Kind::kMapping) FailAt(file_name, root, "expected a mapping");

  const YamlNode* km = root.Find("camera_matrix");
  if (!km) throw Error::BadInput(file_name, "no camera_matrix");
  const Matrix K = ToMatrix(file_name, *km, "camera_matrix");
  if (K.rows != 3 || K.cols != 3) FailAt(file_name, *km, "camera_matrix must be 3×3");

  const YamlNode* dn = root.Find("distortion_coefficients");
  if (!dn) throw Error::BadInput(file_name, "no distortion_coefficients");
  const Matrix D = ToMatrix(file_name, *dn, "distortion_coefficients");
  if (D.rows != 1 && D.cols != 1) {
    FailAt(file_name, *dn, "distortion_coefficients must be 1×n or n×1");
  }

  bool fisheye = false;
  if (const YamlNode* f = root.Find("fisheye_model")) {
    fisheye = ToInt(file_name, *f, "fisheye_model", 0, 1) == 1;
  }
  const DistortionModel model =
      fisheye ? DistortionModel::kFisheye : DistortionModel::kRadialTangential;
  if (!IsValidDistortionCount(model, D.data.size())) {
    FailAt(file_name, *dn,
           std::string("distortion_coefficients: the ") + ToString(model) + " model takes " +
               (fisheye ? "4" : "4, 5 or 8") + " values, got " + std::to_string(D.data.size()));
  }

  int width = 0, height = 0;
  const YamlNode* wn = root.Find("image_width");
  const YamlNode* hn = root.Find("image_height");
  if ((wn == nullptr) != (hn == nullptr)) {
    throw Error::BadInput(file_name, "image_width and image_height must be given together");
  }
  if (wn) {
    width = ToInt(file_name, *wn, "image_width", 1, 1000000);
    height = ToInt(file_name, *hn, "image_height", 1, 1000000);
  }

  std::string name = std::filesystem::path(file_name).stem().string();
  if (const YamlNode* n = root.Find("camera_name")) {
    if (n->kind != YamlNode::Kind::kScalar || n->scalar.empty()) {
      FailAt(file_name, *n, "camera_name must be a non-empty string");
    }
    name = n->scalar;
  }
  if (name.empty()) name = "camera";

  // Pose.
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  ParseCameraPose(root, file_name, assume_unit, &R, &t);

  Eigen::Matrix3d Km;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) Km(i, j) = K.data[static_cast<std::size_t>(3 * i + j)];
  }
  try {
    Camera camera;
    camera.set_name(std::move(name));
    camera.set_image_size(width, height);
    camera.set_K(Km);
    camera.set_distortion(model, D.data);
    camera.set_pose(R, t);
    return camera;
  } catch (const Error& e) {
    throw e.WithFile(file_name);
  }
}

Camera ReadOpenCvYamlCamera(const std::string& path, std::optional<LengthUnit> assume_unit) {
  return ParseOpenCvYamlCamera(ReadFileToString(path), path, assume_unit);
}

std::string SerializeOpenCvYamlCamera(const Camera& camera, LengthUnit unit) {
  std::string out = "%YAML:1.0\n---\n";
  out += "camera_name: " + QuotedString(camera.name()) + "\n";
  if (camera.width() > 0) {
    out += "image_width: " + std::to_string(camera.width()) + "\n";
    out += "image_height: " + std::to_string(camera.height()) + "\n";
  }
  WriteMatrix(
      &out, "camera_matrix", 3, 3,
      {camera.fx(), camera.skew(), camera.cx(), 0.0, camera.fy(), camera.cy(), 0.0, 0.0, 1.0});
  WriteMatrix(&out, "distortion_coefficients", 1, static_cast<int>(camera.distortion().size()),
              camera.distortion());
  out += std::string("fisheye_model: ") +
         (camera.model() == DistortionModel::kFisheye ? "1" : "0") + "\n";
  const Eigen::Matrix3d& R = camera.rotation();
  WriteMatrix(&out, "R", 3, 3,
              {R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2)});
  const Eigen::Vector3d t = camera.translation() * UnitsPerMetre(unit);
  WriteMatrix(&out, "T", 3, 1, {t.x(), t.y(), t.z()});
  out += "length_unit: \"" + std::string(ToString(unit)) + "\"\n";
  return out;
}

void WriteOpenCvYamlCamera(const std::string& path, const Camera& camera, LengthUnit unit) {
  WriteFileAtomically(path, SerializeOpenCvYamlCamera(camera, unit));
}

}  // namespace kt
