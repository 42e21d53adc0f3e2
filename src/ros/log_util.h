#pragma once
// Small helpers of the node's log lines (private to src/ros/).
#include <ros/console.h>
#include <ros/init.h>

#include <cstdio>
#include <iomanip>
#include <sstream>
#include <string>

#include "propeml/io/io.h"

namespace propeml {

inline std::string fmt(double v, int decimals = 2) { return formatFixed(v, decimals); }

/// INFO that also works after ros::shutdown() (rosconsole drops it then),
/// e.g. the final summary written after the spinner stopped.
inline void info(const std::string& line) {
  if (ros::ok()) {
    ROS_INFO_STREAM(line);
  } else {
    std::printf("[ INFO] %s\n", line.c_str());
    std::fflush(stdout);
  }
}

/// ERROR that also works after ros::shutdown().
inline void error(const std::string& line) {
  if (ros::ok()) {
    ROS_ERROR_STREAM(line);
  } else {
    std::fprintf(stderr, "[ERROR] %s\n", line.c_str());
    std::fflush(stderr);
  }
}

}  // namespace propeml
