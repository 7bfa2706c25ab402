// Length units. kinetrace stores every length in metres; files carry their own unit, and
// readers/writers convert at the file boundary with these helpers.
#pragma once

#include <string>
#include <string_view>

namespace kt {

enum class LengthUnit { kMetre, kCentimetre, kMillimetre };

// Metres per unit: 1, 0.01, 0.001.
double MetresPer(LengthUnit unit);

// Units per metre, exactly: 1, 100, 1000. Readers divide file values by it and writers multiply
// by it, which rounds once — multiplying by MetresPer (0.001 is inexact) would round twice.
double UnitsPerMetre(LengthUnit unit);

// The canonical short spelling: "m", "cm", "mm".
std::string_view ToString(LengthUnit unit);

// Parses "m", "cm", "mm" (also "meters", "metres", "millimeters", ...), case-insensitive,
// ignoring surrounding blanks and NUL padding as found in C3D files. Returns false when the
// text names no known length unit.
bool ParseLengthUnit(std::string_view text, LengthUnit* unit);

}  // namespace kt
