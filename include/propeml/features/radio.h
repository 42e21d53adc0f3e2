#pragma once
/// @file propeml/features/radio.h
/// Closed-form radio propagation terms used by the link features.
/// All functions are pure and defined for every finite input (no NaN out).

#include <cmath>

namespace propeml {

/// Speed of light in vacuum [m/s].
constexpr double kSpeedOfLight = 299792458.0;

/// Wavelength [m] of a carrier frequency [Hz].
inline double wavelength_m(double frequency_hz) { return kSpeedOfLight / frequency_hz; }

/// Knife-edge diffraction loss J(v) [dB, >= 0] of ITU-R P.526 (eq. 31):
/// J(v) = 6.9 + 20 log10( sqrt((v - 0.1)^2 + 1) + v - 0.1 ) for v > -0.78,
/// else 0. (J(-0.78) ~ 0, J(0) ~ 6.0, J(1) ~ 13.9, J(2.4) ~ 20.5.)
double knifeEdgeLoss_db(double v);

/// Fresnel-Kirchhoff diffraction parameter of an obstacle of height h [m]
/// relative to the line of sight (h < 0: clearance below/beside the ray) at
/// distances d1, d2 [m] from the two antennas: v = h sqrt(2 (d1 + d2) /
/// (lambda d1 d2)). d1, d2 must be > 0.
inline double fresnelV(double h_m, double d1_m, double d2_m, double wavelength_m) {
  return h_m * std::sqrt(2.0 * (d1_m + d2_m) / (wavelength_m * d1_m * d2_m));
}

/// Radius [m] of the first Fresnel zone at distances d1, d2 from the ends:
/// sqrt(lambda d1 d2 / (d1 + d2)); 0 when d1 or d2 is 0.
inline double fresnelRadius_m(double d1_m, double d2_m, double wavelength_m) {
  const double d = d1_m + d2_m;
  if (!(d1_m > 0.0 && d2_m > 0.0)) return 0.0;
  return std::sqrt(wavelength_m * d1_m * d2_m / d);
}

/// Two-ray ground reflection term [dB] of the paper (reflection coefficient
/// -1): RL = 10 log10 |1 - exp(i 2 pi (l' - l) / lambda)|^2 with
/// l' = sqrt(d^2 + (h_tx + h_rx)^2), l = sqrt(d^2 + (h_tx - h_rx)^2); d is the
/// horizontal distance, h_* the antenna heights above the ground. Between
/// -inf (destructive null) and +6.02 dB (constructive); clamped below at
/// floor_db (e.g. -40 dB). Positive = gain.
double twoRayReflection_db(double horizontal_distance_m, double h_tx_m, double h_rx_m, double wavelength_m,
                           double floor_db);

}  // namespace propeml
