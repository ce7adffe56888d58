# SPDX-License-Identifier: Apache-2.0
# The mofeas C++ core: one library per area folder, linked into mofeas_core.

add_library(mofeas_core
  src/robot/robot_model.cpp
  src/robot/kinematics.cpp
  src/robot/ik.cpp
  src/robot/assets.cpp
  src/collision/scene.cpp
  src/collision/robot_geometry.cpp
  src/collision/checker.cpp
  src/planning/rrt_connect.cpp
  src/labelling/labeller.cpp
  src/labelling/checker_validity.cpp
  src/labelling/batch.cpp
  src/io/shard_io.cpp
  src/io/sha256.cpp
)
add_library(mofeas::core ALIAS mofeas_core)
set_target_properties(mofeas_core PROPERTIES EXPORT_NAME core OUTPUT_NAME mofeas_core)
target_include_directories(mofeas_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(mofeas_core
  PUBLIC Eigen3::Eigen fcl octomap octomath ompl::ompl Threads::Threads
  PRIVATE urdfdom::urdfdom_model tinyxml console_bridge ${HDF5_C_LIBRARIES})
target_include_directories(mofeas_core SYSTEM PRIVATE ${HDF5_C_INCLUDE_DIRS})
target_compile_options(mofeas_core PRIVATE -Wall -Wextra -Wno-unused-parameter)
target_compile_definitions(mofeas_core PRIVATE
  MOFEAS_SOURCE_ASSET_DIR="${PROJECT_SOURCE_DIR}/python/mofeas/assets")

if(MOFEAS_BUILD_PYTHON)
  find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core
    bindings/module.cpp
    bindings/bind_robot.cpp
    bindings/bind_collision.cpp
    bindings/bind_planning.cpp
    bindings/bind_labelling.cpp
    bindings/numpy_convert.cpp
  )
  target_link_libraries(_core PRIVATE mofeas_core)
  install(TARGETS _core LIBRARY DESTINATION mofeas COMPONENT python)
endif()

if(MOFEAS_BUILD_APPS)
  add_executable(mofeas-label apps/mofeas_label.cpp)
  target_link_libraries(mofeas-label PRIVATE mofeas_core CLI11::CLI11)
  target_compile_options(mofeas-label PRIVATE -Wall -Wextra -Wno-unused-parameter)
  if(DEFINED SKBUILD_SCRIPTS_DIR)
    install(TARGETS mofeas-label RUNTIME DESTINATION ${SKBUILD_SCRIPTS_DIR} COMPONENT apps)
  else()
    install(TARGETS mofeas-label RUNTIME DESTINATION bin COMPONENT apps)
  endif()
endif()
