// The synthetic generators' random numbers (tests/synth): std::mt19937_64 through transforms of
// their own, so that a seed gives the same scene with every standard library.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <optional>
#include <random>

namespace geolift::synth {

// Random numbers from the raw 64-bit engine output only: the standard distributions differ between
// standard libraries, these do not.
class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}

  // Uniform in [0, 1), 53 random bits.
  double Uniform01() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform01(); }
  // Uniform in {0, ..., n - 1}.
  int Index(int n) { return std::min(n - 1, static_cast<int>(Uniform01() * n)); }
  bool Chance(double p) { return Uniform01() < p; }

  // Standard normal, Marsaglia's polar method.
  double Normal() {
    if (spare_) {
      const double v = *spare_;
      spare_.reset();
      return v;
    }
    double u = 0, v = 0, s = 0;
    do {
      u = Uniform(-1.0, 1.0);
      v = Uniform(-1.0, 1.0);
      s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    const double f = std::sqrt(-2.0 * std::log(s) / s);
    spare_ = v * f;
    return u * f;
  }
  Eigen::Vector3d Normal3() {
    const double x = Normal(), y = Normal(), z = Normal();
    return {x, y, z};
  }

  // Uniform in the disk of radius r, by rejection from the square.
  Eigen::Vector2d InDisk(double r) {
    while (true) {
      const double x = Uniform(-1.0, 1.0), y = Uniform(-1.0, 1.0);
      if (x * x + y * y <= 1.0) return {r * x, r * y};
    }
  }
  Eigen::Vector2d UnitVector2() {
    while (true) {
      const Eigen::Vector2d v = InDisk(1.0);
      const double n = v.norm();
      if (n > 0.1) return v / n;
    }
  }
  // Uniform on SO(3): a unit quaternion uniform on the 3-sphere, by rejection from the 4-ball.
  Eigen::Quaterniond UniformRotation() {
    while (true) {
      const double w = Uniform(-1.0, 1.0), x = Uniform(-1.0, 1.0), y = Uniform(-1.0, 1.0),
                   z = Uniform(-1.0, 1.0);
      const double n2 = w * w + x * x + y * y + z * z;
      if (n2 > 0.01 && n2 <= 1.0) {
        const double n = std::sqrt(n2);
        return Eigen::Quaterniond(w / n, x / n, y / n, z / n);
      }
    }
  }

 private:
  std::mt19937_64 engine_;
  std::optional<double> spare_;
};

}  // namespace geolift::synth
