// IEEE 754 binary16 ("half", numpy's float16) conversions, for compact feature stacks: C++20 has no
// std::float16_t, and core depends on nothing that has one.
#pragma once

#include <cstddef>
#include <cstdint>

namespace geolift {

// A half-precision float as its 16 bits (little-endian in an .npy file like any other element).
// No default value, so that large arrays of them can be allocated without a zeroing pass.
struct Float16 {
  uint16_t bits;
};

// Rounds to the nearest half, ties to even (as numpy's astype(np.float16)): values beyond 65504
// become infinity, tiny ones subnormal halves or signed zero, NaN stays NaN.
Float16 FloatToHalf(float value);
// Exact: every half is a float.
float HalfToFloat(Float16 half);

// FloatToHalf over an array: with the CPU's F16C instructions where it has them (the same
// rounding), else one by one.
void FloatsToHalves(const float* in, Float16* out, size_t n);

}  // namespace geolift
