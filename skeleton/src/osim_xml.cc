#include "osim_xml.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"

namespace kt::skeleton::osim_xml {
namespace {

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }

std::string Lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  return out;
}

// At most this many characters of offending text are quoted in a message.
constexpr std::size_t kQuoteLimit = 40;

std::string Quote(std::string_view s) {
  if (s.size() <= kQuoteLimit) return "'" + std::string(s) + "'";
  return "'" + std::string(s.substr(0, kQuoteLimit)) + "…'";
}

}  // namespace

std::string_view Trim(std::string_view s) {
  std::size_t b = 0, e = s.size();
  while (b < e && IsSpace(s[b])) ++b;
  while (e > b && IsSpace(s[e - 1])) --e;
  return s.substr(b, e - b);
}

void LoadXml(std::string_view xml, const std::string& source, pugi::xml_document* doc) {
  const pugi::xml_parse_result result =
      doc->load_buffer(xml.data(), xml.size(), pugi::parse_default, pugi::encoding_auto);
  if (!result) {
    throw Error::BadInputAtByte(source, static_cast<std::int64_t>(result.offset),
                                std::string("not well-formed XML: ") + result.description());
  }
  if (!doc->document_element()) throw Error::BadInput(source, "the XML document has no element");
}

std::string ElementPath(pugi::xml_node node) {
  std::vector<std::string> parts;
  for (pugi::xml_node n = node; n && n.type() == pugi::node_element; n = n.parent()) {
    std::string part = n.name();
    const char* name = n.attribute("name").value();
    if (*name) part += "[" + std::string(name) + "]";
    parts.push_back(std::move(part));
  }
  std::reverse(parts.begin(), parts.end());
  std::string path;
  for (const std::string& p : parts) {
    if (!path.empty()) path += '/';
    path += p;
  }
  return path.empty() ? std::string("(document)") : path;
}

void Fail(const std::string& source, pugi::xml_node node, const std::string& problem) {
  throw Error::BadInput(source, ElementPath(node) + ": " + problem);
}

std::string_view Text(pugi::xml_node node) { return Trim(node.child_value()); }

std::vector<double> Numbers(const std::string& source, pugi::xml_node node) {
  const std::string_view text = Text(node);
  std::vector<double> out;
  std::size_t i = 0;
  while (i < text.size()) {
    while (i < text.size() && IsSpace(text[i])) ++i;
    if (i >= text.size()) break;
    std::size_t j = i;
    while (j < text.size() && !IsSpace(text[j])) ++j;
    std::string_view token = text.substr(i, j - i);
    std::string_view digits = token;
    if (!digits.empty() && digits.front() == '+') digits.remove_prefix(1);
    double value = 0.0;
    const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), value);
    if (digits.empty() || ec != std::errc() || end != digits.data() + digits.size()) {
      Fail(source, node, "expected a number, found " + Quote(token));
    }
    out.push_back(value);
    i = j;
  }
  return out;
}

std::vector<double> FiniteNumbers(const std::string& source, pugi::xml_node node,
                                  std::size_t count) {
  std::vector<double> v = Numbers(source, node);
  if (v.size() != count) {
    Fail(source, node,
         "expected " + std::to_string(count) + " numbers, found " + std::to_string(v.size()));
  }
  for (double x : v) {
    if (!std::isfinite(x)) Fail(source, node, "numbers must be finite");
  }
  return v;
}

double FiniteNumber(const std::string& source, pugi::xml_node node) {
  return FiniteNumbers(source, node, 1)[0];
}

bool Bool(const std::string& source, pugi::xml_node node) {
  const std::string v = Lower(Text(node));
  if (v == "true" || v == "1") return true;
  if (v == "false" || v == "0") return false;
  Fail(source, node, "expected true or false, found " + Quote(Text(node)));
}

std::vector<std::string> Words(pugi::xml_node node) {
  const std::string_view text = Text(node);
  std::vector<std::string> out;
  std::size_t i = 0;
  while (i < text.size()) {
    while (i < text.size() && IsSpace(text[i])) ++i;
    std::size_t j = i;
    while (j < text.size() && !IsSpace(text[j])) ++j;
    if (j > i) out.emplace_back(text.substr(i, j - i));
    i = j;
  }
  return out;
}

}  // namespace kt::skeleton::osim_xml
