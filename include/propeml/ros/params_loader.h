#pragma once
/// @file params_loader.h
/// Fills NodeParams from the parameter server (the node's private
/// namespace), once, at start-up. Strict: a key of the wrong type, an
/// unknown key (a typo would otherwise be a silent fallback to the default)
/// or an invalid value throws ParamError naming the key and the value.

#include <ros/node_handle.h>
#include <xmlrpcpp/XmlRpcValue.h>

#include "propeml/ros/node_params.h"

namespace propeml {

/// Parses a parameter tree (the struct under the node's private namespace)
/// and validates the result. Keys absent from the tree keep their defaults.
NodeParams parseNodeParams(const XmlRpc::XmlRpcValue& root);

/// parseNodeParams() of everything under `private_nh`'s namespace.
NodeParams loadNodeParams(const ros::NodeHandle& private_nh);

}  // namespace propeml
