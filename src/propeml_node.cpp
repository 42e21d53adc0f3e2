// propeml_node: see README.md (parameters, topics, services) and config/propeml.yaml.
#include <ros/ros.h>

#include "propeml/ros/params_loader.h"
#include "propeml/ros/propeml_node.h"

#include <cstdio>

int main(int argc, char** argv) {
  std::setvbuf(stdout, nullptr, _IOLBF, 0);  // log lines appear as they are written, even through a pipe
  ros::init(argc, argv, "propeml");
  ros::NodeHandle nh, pnh("~");
  try {
    const propeml::NodeParams params = propeml::loadNodeParams(pnh);  // validated: throws ParamError
    propeml::PropemlNode node(nh, pnh, params);
    ros::AsyncSpinner spinner(4);
    spinner.start();
    ros::waitForShutdown();
  } catch (const std::exception& e) {
    ROS_FATAL("propeml: %s", e.what());
    return 1;
  }
  return 0;
}
