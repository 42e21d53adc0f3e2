// propeml_node: see README.md (parameters, topics, services) and config/propeml.yaml.
#include <ros/ros.h>

#include <cstdio>
#include <memory>

#include "propeml/ros/params_loader.h"
#include "propeml/ros/node.h"

int main(int argc, char** argv) {
  std::setvbuf(stdout, nullptr, _IOLBF, 0);  // log lines appear as they are written, even through a pipe
  ros::init(argc, argv, "propeml");
  ros::NodeHandle nh, pnh("~");
  std::unique_ptr<propeml::PropemlNode> node;
  try {
    const propeml::NodeParams params = propeml::loadNodeParams(pnh);  // validated: throws ParamError
    node = std::make_unique<propeml::PropemlNode>(nh, pnh, params);
  } catch (const std::exception& e) {
    ROS_FATAL("propeml: %s", e.what());
    return 1;
  }
  ros::AsyncSpinner spinner(4);
  spinner.start();
  ros::waitForShutdown();
  spinner.stop();
  node->shutdown();  // saves the models and the final map (on_shutdown)
  return 0;
}
