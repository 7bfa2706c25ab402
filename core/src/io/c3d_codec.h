// Internal to the C3D reader and writer: 16-bit integers and 32-bit floats in the byte order
// and float format of each C3D processor type.
//
// Intel: little-endian, IEEE. DEC: little-endian integers; F-floats stored as two
// little-endian 16-bit words, the first holding sign, exponent and high fraction, so the
// bytes [b2, b3, b0, b1] read as a little-endian IEEE single give 4 × the value (exponent
// bias 128 with a 0.1f mantissa instead of 127 with 1.f). MIPS: big-endian, IEEE.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/c3d.h"
#include "text_parse.h"

namespace kt::c3d_internal {

class Codec {
 public:
  explicit Codec(C3dProcessor processor) : processor_(processor) {}

  C3dProcessor processor() const { return processor_; }

  std::uint16_t U16(const std::uint8_t* p) const {
    if (processor_ == C3dProcessor::kMips) return static_cast<std::uint16_t>(p[0] << 8 | p[1]);
    return static_cast<std::uint16_t>(p[1] << 8 | p[0]);
  }
  std::int16_t I16(const std::uint8_t* p) const { return static_cast<std::int16_t>(U16(p)); }

  float F32(const std::uint8_t* p) const {
    switch (processor_) {
      case C3dProcessor::kIntel:
        return FromBits(static_cast<std::uint32_t>(p[0]) | static_cast<std::uint32_t>(p[1]) << 8 |
                        static_cast<std::uint32_t>(p[2]) << 16 |
                        static_cast<std::uint32_t>(p[3]) << 24);
      case C3dProcessor::kMips:
        return FromBits(static_cast<std::uint32_t>(p[3]) | static_cast<std::uint32_t>(p[2]) << 8 |
                        static_cast<std::uint32_t>(p[1]) << 16 |
                        static_cast<std::uint32_t>(p[0]) << 24);
      case C3dProcessor::kDec:
        return DecToFloat(static_cast<std::uint32_t>(p[2]) | static_cast<std::uint32_t>(p[3]) << 8 |
                          static_cast<std::uint32_t>(p[0]) << 16 |
                          static_cast<std::uint32_t>(p[1]) << 24);
    }
    return 0.0f;
  }

  void PutU16(std::uint8_t* p, std::uint16_t v) const {
    if (processor_ == C3dProcessor::kMips) {
      p[0] = static_cast<std::uint8_t>(v >> 8);
      p[1] = static_cast<std::uint8_t>(v);
    } else {
      p[0] = static_cast<std::uint8_t>(v);
      p[1] = static_cast<std::uint8_t>(v >> 8);
    }
  }
  void PutI16(std::uint8_t* p, std::int16_t v) const { PutU16(p, static_cast<std::uint16_t>(v)); }

  // Throws kt::Error (kUsage) for values a DEC F-float cannot hold: |v| ≥ 2^127, non-zero
  // |v| < 2^-128 (IEEE subnormals), inf, NaN.
  void PutF32(std::uint8_t* p, float v) const {
    std::uint32_t b;
    switch (processor_) {
      case C3dProcessor::kIntel:
        b = ToBits(v);
        p[0] = static_cast<std::uint8_t>(b);
        p[1] = static_cast<std::uint8_t>(b >> 8);
        p[2] = static_cast<std::uint8_t>(b >> 16);
        p[3] = static_cast<std::uint8_t>(b >> 24);
        return;
      case C3dProcessor::kMips:
        b = ToBits(v);
        p[3] = static_cast<std::uint8_t>(b);
        p[2] = static_cast<std::uint8_t>(b >> 8);
        p[1] = static_cast<std::uint8_t>(b >> 16);
        p[0] = static_cast<std::uint8_t>(b >> 24);
        return;
      case C3dProcessor::kDec:
        b = FloatToDec(v);
        p[2] = static_cast<std::uint8_t>(b);
        p[3] = static_cast<std::uint8_t>(b >> 8);
        p[0] = static_cast<std::uint8_t>(b >> 16);
        p[1] = static_cast<std::uint8_t>(b >> 24);
        return;
    }
  }

 private:
  static float FromBits(std::uint32_t b) {
    float f;
    std::memcpy(&f, &b, 4);
    return f;
  }
  static std::uint32_t ToBits(float f) {
    std::uint32_t b;
    std::memcpy(&b, &f, 4);
    return b;
  }

  // `b`: the F-float's 32 bits (sign 31, exponent 30..23, fraction 22..0).
  static float DecToFloat(std::uint32_t b) {
    const std::uint32_t exponent = (b >> 23) & 0xFF;
    if (exponent == 0) return 0.0f;  // zero (or the reserved operand, read as zero)
    if (exponent < 255) return FromBits(b) * 0.25f;
    // Exponent 255 is a NaN/infinity pattern in IEEE but an ordinary large DEC number.
    const double mantissa = 0.5 + static_cast<double>(b & 0x7FFFFF) / 16777216.0;
    const double value = std::ldexp(mantissa, 255 - 128);
    return static_cast<float>((b >> 31) ? -value : value);
  }

  static std::uint32_t FloatToDec(float v) {
    if (!std::isfinite(v)) throw Error::Usage("cannot store a non-finite value as a DEC float");
    if (v == 0.0f) return 0;
    int ex = 0;
    const double m = std::frexp(std::fabs(static_cast<double>(v)), &ex);  // |v| = m·2^ex
    const int exponent = ex + 128;
    if (exponent <= 0 || exponent > 255) {
      throw Error::Usage("value " + FormatNumber(v) + " is outside the DEC float range");
    }
    const auto fraction = static_cast<std::uint32_t>(std::ldexp(2.0 * m - 1.0, 23));
    return (v < 0 ? 0x80000000u : 0u) | static_cast<std::uint32_t>(exponent) << 23 | fraction;
  }

  C3dProcessor processor_;
};

}  // namespace kt::c3d_internal
