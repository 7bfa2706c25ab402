#include "kinetrace/core/units.h"

#include <algorithm>
#include <cctype>
#include <string>

namespace kt {

double MetresPer(LengthUnit unit) {
  switch (unit) {
    case LengthUnit::kMetre:
      return 1.0;
    case LengthUnit::kCentimetre:
      return 0.01;
    case LengthUnit::kMillimetre:
      return 0.001;
  }
  return 1.0;
}

double UnitsPerMetre(LengthUnit unit) {
  switch (unit) {
    case LengthUnit::kMetre:
      return 1.0;
    case LengthUnit::kCentimetre:
      return 100.0;
    case LengthUnit::kMillimetre:
      return 1000.0;
  }
  return 1.0;
}

std::string_view ToString(LengthUnit unit) {
  switch (unit) {
    case LengthUnit::kMetre:
      return "m";
    case LengthUnit::kCentimetre:
      return "cm";
    case LengthUnit::kMillimetre:
      return "mm";
  }
  return "m";
}

bool ParseLengthUnit(std::string_view text, LengthUnit* unit) {
  std::string s;
  for (char c : text) {
    if (c == '\0' || std::isspace(static_cast<unsigned char>(c))) continue;
    s.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(c))));
  }
  if (s == "m" || s == "meter" || s == "meters" || s == "metre" || s == "metres") {
    *unit = LengthUnit::kMetre;
  } else if (s == "cm" || s == "centimeter" || s == "centimeters" || s == "centimetre" ||
             s == "centimetres") {
    *unit = LengthUnit::kCentimetre;
  } else if (s == "mm" || s == "millimeter" || s == "millimeters" || s == "millimetre" ||
             s == "millimetres") {
    *unit = LengthUnit::kMillimetre;
  } else {
    return false;
  }
  return true;
}

}  // namespace kt
