#include "core/float16.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <vector>

#include "core/npy.h"

namespace geolift {
namespace {

uint16_t Bits(float f) { return FloatToHalf(f).bits; }

// Bit patterns from the IEEE 754 binary16 definition (sign 1, exponent 5 bias 15, mantissa 10).
TEST(Float16, KnownValuesHaveTheirBits) {
  EXPECT_EQ(Bits(0.0f), 0x0000);
  EXPECT_EQ(Bits(-0.0f), 0x8000);
  EXPECT_EQ(Bits(1.0f), 0x3c00);
  EXPECT_EQ(Bits(-2.0f), 0xc000);
  EXPECT_EQ(Bits(0.5f), 0x3800);
  EXPECT_EQ(Bits(65504.0f), 0x7bff);               // the largest half
  EXPECT_EQ(Bits(65536.0f), 0x7c00);               // beyond: infinity
  EXPECT_EQ(Bits(std::ldexp(1.0f, -14)), 0x0400);  // the smallest normal
  EXPECT_EQ(Bits(std::ldexp(1.0f, -24)), 0x0001);  // the smallest subnormal
  EXPECT_EQ(Bits(std::ldexp(1.0f, -26)), 0x0000);  // below half of it: zero
  EXPECT_EQ(Bits(std::numeric_limits<float>::infinity()), 0x7c00);
  EXPECT_EQ(Bits(-std::numeric_limits<float>::infinity()), 0xfc00);
  const uint16_t nan = Bits(std::numeric_limits<float>::quiet_NaN());
  EXPECT_EQ(nan & 0x7c00, 0x7c00);
  EXPECT_NE(nan & 0x03ff, 0);
}

TEST(Float16, RoundsToNearestTiesToEven) {
  // 1 + 2^-11 lies halfway between 1 and 1 + 2^-10: ties go to the even mantissa (1).
  EXPECT_EQ(Bits(1.0f + std::ldexp(1.0f, -11)), 0x3c00);
  // 1 + 3 * 2^-11 lies halfway between 1 + 2^-10 (odd) and 1 + 2^-9 (even).
  EXPECT_EQ(Bits(1.0f + 3 * std::ldexp(1.0f, -11)), 0x3c02);
  // Just above halfway rounds up.
  EXPECT_EQ(Bits(1.0f + std::ldexp(1.0f, -11) + std::ldexp(1.0f, -20)), 0x3c01);
  // 65519 rounds down to 65504, 65520 (halfway to 65536) up to infinity.
  EXPECT_EQ(Bits(65519.0f), 0x7bff);
  EXPECT_EQ(Bits(65520.0f), 0x7c00);
  // 1.5 * 2^-24 is halfway between subnormals 1 and 2: to 2 (even).
  EXPECT_EQ(Bits(1.5f * std::ldexp(1.0f, -24)), 0x0002);
}

TEST(Float16, EveryHalfRoundTripsExactly) {
  for (uint32_t bits = 0; bits < 0x10000; ++bits) {
    const Float16 h{static_cast<uint16_t>(bits)};
    const float f = HalfToFloat(h);
    if (std::isnan(f)) {
      EXPECT_EQ(bits & 0x7c00, 0x7c00u);
      continue;
    }
    ASSERT_EQ(FloatToHalf(f).bits, bits) << "half 0x" << std::hex << bits << " = " << f;
  }
  EXPECT_EQ(HalfToFloat({0x3555}), 0.333251953125f);
}

TEST(Float16, ArraysConvertAsOneByOne) {
  // Every half's float, the midpoints between neighbours (ties to even) and values beyond: the
  // array path (F16C where the CPU has it) rounds like FloatToHalf.
  std::vector<float> in;
  for (uint32_t bits = 0; bits < 0x7c00; bits += 7) {
    const float a = HalfToFloat({static_cast<uint16_t>(bits)});
    const float b = HalfToFloat({static_cast<uint16_t>(bits + 1)});
    in.insert(in.end(), {a, -a, 0.5f * (a + b), std::nextafter(0.5f * (a + b), b)});
  }
  in.insert(in.end(), {1e6f, -1e6f, 65520.0f, std::numeric_limits<float>::infinity()});
  std::vector<Float16> out(in.size());
  FloatsToHalves(in.data(), out.data(), in.size());
  for (size_t i = 0; i < in.size(); ++i) ASSERT_EQ(out[i].bits, FloatToHalf(in[i]).bits) << in[i];
}

TEST(Float16, NpyFilesHoldF2) {
  const std::filesystem::path path =
      std::filesystem::temp_directory_path() / "geolift_float16_test.npy";
  std::vector<Float16> values = {FloatToHalf(0.25f), FloatToHalf(-3.0f), FloatToHalf(1000.0f)};
  WriteNpy(path, values, {3});
  const NpyArray a = ReadNpy(path);
  std::filesystem::remove(path);
  EXPECT_EQ(a.dtype, NpyDtype::kFloat16);
  EXPECT_EQ(NpyDescr(NpyDtype::kFloat16), "<f2");
  EXPECT_EQ(a.AsFloat(), (std::vector<float>{0.25f, -3.0f, 1000.0f}));
  EXPECT_NE(NpyHeader(a.View()).find("'descr': '<f2'"), std::string::npos);
}

}  // namespace
}  // namespace geolift
