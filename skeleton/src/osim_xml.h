// Internal helpers shared by the OpenSim XML readers (osim_import.cc, ik_setup.cc): loading XML
// from memory with byte-offset errors, element paths for messages, and strict parsing of the
// numbers, booleans and names OpenSim writes as element text.
#pragma once

#include <pugixml.hpp>
#include <string>
#include <string_view>
#include <vector>

namespace kt::skeleton::osim_xml {

// Whitespace (space, tab, CR, LF) removed at both ends.
std::string_view Trim(std::string_view s);

// Parses `xml` into `doc`. Throws kt::Error::BadInputAtByte(source, offset, …) with pugixml's
// description when the text is not well-formed XML, and BadInput when it holds no element.
void LoadXml(std::string_view xml, const std::string& source, pugi::xml_document* doc);

// "Model[subject01]/BodySet/objects/Body[femur_r]/…": the element names from the root down to
// `node`, each with its name attribute in brackets when it has one.
std::string ElementPath(pugi::xml_node node);

// Throws kt::Error::BadInput(source, ElementPath(node) + ": " + problem).
[[noreturn]] void Fail(const std::string& source, pugi::xml_node node, const std::string& problem);

// The trimmed text of an element.
std::string_view Text(pugi::xml_node node);

// The whitespace-separated numbers of an element's text (decimal, with optional exponent;
// "inf"/"infinity"/"nan" in any case are accepted here and rejected by the callers that need
// finite values). Throws (Fail) on any other token.
std::vector<double> Numbers(const std::string& source, pugi::xml_node node);

// Exactly `count` numbers, each finite, else Fail.
std::vector<double> FiniteNumbers(const std::string& source, pugi::xml_node node,
                                  std::size_t count);

// One finite number.
double FiniteNumber(const std::string& source, pugi::xml_node node);

// "true"/"false" (any case) or "1"/"0", else Fail.
bool Bool(const std::string& source, pugi::xml_node node);

// The whitespace-separated words of an element's text.
std::vector<std::string> Words(pugi::xml_node node);

}  // namespace kt::skeleton::osim_xml
