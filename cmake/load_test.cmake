# propeml_load_test: load generator and meter for propeml_node (3 robots x
# 10 Hz x ~30k-point scans, predict_rss latency); run it with
# scripts/load_test.sh. Included from CMakeLists.txt after cmake/ros_node.cmake
# (propeml_ros brings propeml_core, the catkin libraries and the generated
# message headers).
add_executable(propeml_load_test test/load/propeml_load_test.cpp)
target_link_libraries(propeml_load_test PRIVATE propeml_ros propeml_cli)
target_compile_options(propeml_load_test PRIVATE ${PROPEML_WARNINGS})
