#include "propeml/learning/online_schedule.h"

#include <cmath>

namespace propeml {

bool OnlineSchedule::due(double t_s) {
  if (!started_) {
    started_ = true;
    next_ = t_s + period_s_;
    return false;
  }
  if (!(t_s >= next_)) return false;
  boundary_ = next_;
  // the first boundary after t_s (added up, as the boundaries before it were)
  const double skip = std::floor((t_s - next_) / period_s_);
  if (skip > 1e6) next_ += skip * period_s_;  // a jump far ahead: no loop over it
  while (next_ <= t_s) next_ += period_s_;
  return true;
}

}  // namespace propeml
