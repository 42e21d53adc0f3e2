#include <gtest/gtest.h>

#include <cmath>
#include <complex>

#include "propeml/features/radio.h"

namespace propeml {
namespace {

TEST(Radio, WavelengthAt2400MHz) { EXPECT_NEAR(wavelength_m(2.4e9), 0.124914, 1e-6); }

TEST(Radio, KnifeEdgeMatchesP526Values) {
  // ITU-R P.526 Fig. 9 / eq. (31) values, within 0.15 dB.
  EXPECT_NEAR(knifeEdgeLoss_db(-0.78), 0.0, 0.15);
  EXPECT_NEAR(knifeEdgeLoss_db(0.0), 6.0, 0.15);
  EXPECT_NEAR(knifeEdgeLoss_db(1.0), 13.9, 0.15);
  EXPECT_NEAR(knifeEdgeLoss_db(2.4), 20.5, 0.15);
}

TEST(Radio, KnifeEdgeIsZeroBelowThresholdAndIncreasing) {
  EXPECT_EQ(knifeEdgeLoss_db(-0.79), 0.0);
  EXPECT_EQ(knifeEdgeLoss_db(-5.0), 0.0);
  double prev = knifeEdgeLoss_db(-0.77);
  EXPECT_GE(prev, 0.0);
  for (double v = -0.7; v < 10.0; v += 0.1) {
    const double j = knifeEdgeLoss_db(v);
    EXPECT_GT(j, prev) << "v = " << v;
    prev = j;
  }
}

TEST(Radio, FresnelRadiusAndV) {
  const double lambda = 0.125;
  // mid-link of 100 m: sqrt(lambda * 50 * 50 / 100) = sqrt(3.125)
  EXPECT_NEAR(fresnelRadius_m(50, 50, lambda), std::sqrt(3.125), 1e-12);
  EXPECT_EQ(fresnelRadius_m(0, 100, lambda), 0.0);
  // an obstacle edge exactly on the first Fresnel ellipsoid has |v| = sqrt(2)
  const double r = fresnelRadius_m(30, 70, lambda);
  EXPECT_NEAR(fresnelV(-r, 30, 70, lambda), -std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(fresnelV(r, 30, 70, lambda), std::sqrt(2.0), 1e-12);
}

TEST(Radio, TwoRayAgainstHandComputation) {
  const double lambda = wavelength_m(2.4e9);
  // d = 19 m, both antennas 0.8 m above the floor: l' - l = 0.0672494 m,
  // 10 log10 |1 - exp(i 2 pi 0.0672494 / 0.1249135)|^2 = 5.957 dB (by hand).
  EXPECT_NEAR(twoRayReflection_db(19.0, 0.8, 0.8, lambda, -40.0), 5.957, 1e-3);
  // d = 10 m, heights 1 m and 2 m: l' - l = 0.390431 m -> -2.283 dB.
  EXPECT_NEAR(twoRayReflection_db(10.0, 1.0, 2.0, lambda, -40.0), -2.283, 1e-3);
  // The same through the complex formula, over a range of geometries.
  for (double d = 1.0; d < 300.0; d *= 1.37) {
    for (double h1 : {0.2, 0.5, 1.3}) {
      for (double h2 : {0.3, 0.9}) {
        const double lp = std::sqrt(d * d + (h1 + h2) * (h1 + h2));
        const double l = std::sqrt(d * d + (h1 - h2) * (h1 - h2));
        const double ref =
            10.0 * std::log10(std::norm(1.0 - std::exp(std::complex<double>(0.0, 2.0 * M_PI * (lp - l) / lambda))));
        EXPECT_NEAR(twoRayReflection_db(d, h1, h2, lambda, -200.0), std::max(ref, -200.0), 1e-6)
            << d << " " << h1 << " " << h2;
      }
    }
  }
}

TEST(Radio, TwoRayClampsDestructiveNulls) {
  const double lambda = wavelength_m(2.4e9);
  // Zero heights: l' == l, a perfect null, clamped to the floor.
  EXPECT_EQ(twoRayReflection_db(10.0, 0.0, 0.5, lambda, -40.0), -40.0);
  // Never above +6.02 dB (constructive), never below the floor.
  for (double d = 0.5; d < 1000.0; d *= 1.01) {
    const double rl = twoRayReflection_db(d, 0.6, 0.7, lambda, -40.0);
    EXPECT_GE(rl, -40.0);
    EXPECT_LE(rl, 10.0 * std::log10(4.0) + 1e-9);
  }
}

}  // namespace
}  // namespace propeml
