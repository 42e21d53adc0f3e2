#include "propeml/features/radio.h"

#include <algorithm>
#include <cmath>

namespace propeml {

double knifeEdgeLoss_db(double v) {
  if (!(v > -0.78)) return 0.0;
  const double a = v - 0.1;
  return 6.9 + 20.0 * std::log10(std::sqrt(a * a + 1.0) + a);
}

double twoRayReflection_db(double horizontal_distance_m, double h_tx_m, double h_rx_m, double wavelength_m,
                           double floor_db) {
  const double d2 = horizontal_distance_m * horizontal_distance_m;
  const double l_reflected = std::sqrt(d2 + (h_tx_m + h_rx_m) * (h_tx_m + h_rx_m));
  const double l_direct = std::sqrt(d2 + (h_tx_m - h_rx_m) * (h_tx_m - h_rx_m));
  // l' - l without cancellation: (l'^2 - l^2) / (l' + l) = 4 h_tx h_rx / (l' + l)
  const double path_difference = 4.0 * h_tx_m * h_rx_m / (l_reflected + l_direct);
  // |1 - exp(i phi)|^2 = 2 - 2 cos(phi) = 4 sin^2(phi / 2)
  const double s = std::sin(M_PI * path_difference / wavelength_m);
  const double power = 4.0 * s * s;
  if (!(power > 0.0)) return floor_db;
  return std::max(10.0 * std::log10(power), floor_db);
}

}  // namespace propeml
