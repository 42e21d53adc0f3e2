# libFuzzer targets of test/fuzz (PROPEML_BUILD_FUZZ=ON, clang only). The
# compile flags (ASan + UBSan + coverage on every target, the core library
# included) are set in CMakeLists.txt before any target; this file adds the
# fuzz targets. Run one: scripts/fuzz.sh TARGET SECONDS; CI: scripts/test.sh.

set(PROPEML_FUZZ_TARGETS fuzz_mission fuzz_pcd fuzz_model fuzz_link_query)

add_executable(fuzz_mission test/fuzz/fuzz_mission.cpp)
add_executable(fuzz_pcd test/fuzz/fuzz_pcd.cpp)
add_executable(fuzz_model test/fuzz/fuzz_model.cpp)
add_executable(fuzz_link_query test/fuzz/fuzz_link_query.cpp)
target_compile_definitions(fuzz_link_query PRIVATE
  PROPEML_FUZZ_MODELS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/test/fuzz/corpus/fuzz_model")

# The ROS-side targets call the wrapper's parameter loader and message
# conversions (no node, no roscore): they link those four files of the
# wrapper, built here with the same flags, instead of all of propeml_ros
# (whose other ten files no fuzz target calls: ~160 s of the fuzz tree's
# build on 2 cores).
if(PROPEML_WITH_ROS)
  find_package(yaml-cpp REQUIRED)  # Debian libyaml-cpp-dev: the yaml text of the parameter target
  add_library(propeml_fuzz_ros STATIC
    src/ros/conversions.cpp src/ros/diagnostics.cpp src/ros/node_params.cpp src/ros/params_loader.cpp)
  target_include_directories(propeml_fuzz_ros PUBLIC include ${CATKIN_DEVEL_PREFIX}/${CATKIN_GLOBAL_INCLUDE_DESTINATION})
  target_include_directories(propeml_fuzz_ros SYSTEM PUBLIC ${catkin_INCLUDE_DIRS})
  target_link_libraries(propeml_fuzz_ros PUBLIC propeml_core ${catkin_LIBRARIES})
  target_compile_options(propeml_fuzz_ros PRIVATE ${PROPEML_WARNINGS})
  add_dependencies(propeml_fuzz_ros ${${PROJECT_NAME}_EXPORTED_TARGETS})
  add_executable(fuzz_params_yaml test/fuzz/fuzz_params_yaml.cpp)
  target_link_libraries(fuzz_params_yaml PRIVATE propeml_fuzz_ros yaml-cpp)
  add_executable(fuzz_pointcloud2 test/fuzz/fuzz_pointcloud2.cpp)
  target_link_libraries(fuzz_pointcloud2 PRIVATE propeml_fuzz_ros)
  list(APPEND PROPEML_FUZZ_TARGETS fuzz_params_yaml fuzz_pointcloud2)
endif()

foreach(t ${PROPEML_FUZZ_TARGETS})
  target_include_directories(${t} PRIVATE test)
  target_link_libraries(${t} PRIVATE propeml_core)
  target_compile_options(${t} PRIVATE ${PROPEML_WARNINGS})
  target_link_options(${t} PRIVATE -fsanitize=fuzzer)
endforeach()
add_custom_target(propeml_fuzz DEPENDS ${PROPEML_FUZZ_TARGETS})
