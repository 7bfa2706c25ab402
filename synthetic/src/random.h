// Deterministic per-pixel randomness shared by the renderer's noise and the sensor model.
#pragma once

#include <cstdint>
#include <vector>

namespace kt::synthetic::internal {

// splitmix64: a bijective 64-bit mixer.
inline std::uint64_t Mix(std::uint64_t z) {
  z += 0x9e3779b97f4a7c15ull;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

// The standard normal quantiles Φ⁻¹((k + 0.5) / 65536), k ∈ [0, 65536): a 16-bit uniform index
// into this table is a normal deviate truncated at ±4.33 σ (variance 1 − 2e-4).
const std::vector<float>& NormalTable();

}  // namespace kt::synthetic::internal
