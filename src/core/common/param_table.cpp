#include "propeml/common/param_table.h"

#include <cstdio>
#include <cstdlib>


namespace propeml {

namespace {

/// The shortest text of v that reads back exactly, in exponent form (1.5e+06
/// -> mantissa "1.5", exponent "6") or fixed form ("0.45", "60").
void shortest(double v, bool exponent, std::string& mant, std::string& exp) {
  char buf[64];
  for (int prec = 0; prec <= 17; ++prec) {
    std::snprintf(buf, sizeof buf, exponent ? "%.*e" : "%.*f", prec, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  std::string s = buf;
  const std::size_t e = s.find('e');
  mant = s.substr(0, e);
  exp.clear();
  if (e == std::string::npos) return;
  exp = s.substr(e + 1);
  std::string sign = exp[0] == '-' ? "-" : "";
  exp = exp.substr(1);
  while (exp.size() > 1 && exp[0] == '0') exp = exp.substr(1);
  exp = sign + exp;
}

bool wantsExponent(double v, double big) { return std::fabs(v) >= big || (v != 0.0 && std::fabs(v) < 1e-4); }

}  // namespace

std::string formatParamNumber(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  std::string mant, exp;
  const bool e = wantsExponent(v, 1e5);
  shortest(v, e, mant, exp);
  return e ? mant + "e" + exp : mant;
}

std::string formatYamlDouble(double v) {
  if (!std::isfinite(v)) return formatParamNumber(v);
  std::string mant, exp;
  const bool e = wantsExponent(v, 1e6);
  shortest(v, e, mant, exp);
  if (mant.find('.') == std::string::npos) mant += ".0";
  if (!e) return mant;
  return mant + "e" + (exp[0] == '-' ? exp : "+" + exp);
}

std::string ParamRange::text() const {
  const bool has_lo = std::isfinite(lo), has_hi = std::isfinite(hi);
  if (has_lo && has_hi) {
    return std::string(lo_open ? "(" : "[") + formatParamNumber(lo) + ", " + formatParamNumber(hi) +
           (hi_open ? ")" : "]");
  }
  if (has_lo) return std::string(lo_open ? "> " : ">= ") + formatParamNumber(lo);
  if (has_hi) return std::string(hi_open ? "< " : "<= ") + formatParamNumber(hi);
  return "";
}

}  // namespace propeml
