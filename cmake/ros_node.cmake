# The thin ROS wrapper (params loader, message conversions, node class), the
# node executable and the wrapper's tests.
add_library(propeml_ros
  src/ros/conversions.cpp
  src/ros/node_params.cpp
  src/ros/params_loader.cpp
  src/ros/propeml_node.cpp)
target_include_directories(propeml_ros PUBLIC include ${CATKIN_DEVEL_PREFIX}/${CATKIN_GLOBAL_INCLUDE_DESTINATION})
target_include_directories(propeml_ros SYSTEM PUBLIC ${catkin_INCLUDE_DIRS})
target_link_libraries(propeml_ros PUBLIC propeml_core ${catkin_LIBRARIES})
target_compile_options(propeml_ros PRIVATE ${PROPEML_WARNINGS})
add_dependencies(propeml_ros ${${PROJECT_NAME}_EXPORTED_TARGETS})

add_executable(propeml_node src/propeml_node.cpp)
target_link_libraries(propeml_node PRIVATE propeml_ros)
target_compile_options(propeml_node PRIVATE ${PROPEML_WARNINGS})

install(TARGETS propeml_ros
  ARCHIVE DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION})
install(TARGETS propeml_node RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY launch config rviz DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION} OPTIONAL)
