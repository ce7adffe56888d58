# SPDX-License-Identifier: Apache-2.0
# The mofeas C++ core: one library per area folder, linked into mofeas_core.

# A pip install puts mofeas-label in the environment's scripts folder (<venv>/bin) and the package in its
# platlib (<venv>/lib/pythonX.Y/site-packages): the installed binary finds torch's libraries and the Panda
# through this relative path ($ORIGIN-based), wherever the environment is.
if(DEFINED SKBUILD_SCRIPTS_DIR)
  find_package(Python 3.10 REQUIRED COMPONENTS Interpreter)
  execute_process(
    COMMAND ${Python_EXECUTABLE} -c
      "import os, sysconfig; print(os.path.relpath(sysconfig.get_path('platlib'), sysconfig.get_path('scripts')))"
    OUTPUT_VARIABLE MOFEAS_SCRIPTS_TO_PLATLIB OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
endif()

add_library(mofeas_core
  src/robot/robot_model.cpp
  src/robot/kinematics.cpp
  src/robot/ik.cpp
  src/robot/assets.cpp
  src/collision/scene.cpp
  src/collision/robot_geometry.cpp
  src/collision/checker.cpp
  src/collision/convex_hull.cpp
  src/planning/rrt_connect.cpp
  src/planning/plan_in_scene.cpp
  src/labelling/labeller.cpp
  src/labelling/checker_validity.cpp
  src/labelling/batch.cpp
  src/labelling/shard_input.cpp
  src/io/hdf5.cpp
  src/io/shards.cpp
  src/io/label_files.cpp
  src/io/shard_schema.cpp
  src/io/sha256.cpp
  src/geometry/farthest_point_sampling.cpp
)
add_library(mofeas::core ALIAS mofeas_core)
set_target_properties(mofeas_core PROPERTIES EXPORT_NAME core OUTPUT_NAME mofeas_core)
target_include_directories(mofeas_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(mofeas_core
  PUBLIC Eigen3::Eigen fcl octomap octomath ompl::ompl Threads::Threads
  PRIVATE urdfdom::urdfdom_model tinyxml console_bridge Qhull::qhull_r OpenSSL::Crypto ${HDF5_C_LIBRARIES})
target_include_directories(mofeas_core SYSTEM PRIVATE ${HDF5_C_INCLUDE_DIRS})
target_compile_options(mofeas_core PRIVATE -Wall -Wextra -Wno-unused-parameter)
target_compile_definitions(mofeas_core PRIVATE
  MOFEAS_SOURCE_ASSET_DIR="${PROJECT_SOURCE_DIR}/python/mofeas/assets")
if(MOFEAS_SCRIPTS_TO_PLATLIB)
  target_compile_definitions(mofeas_core PRIVATE MOFEAS_PROGRAM_TO_ASSETS="${MOFEAS_SCRIPTS_TO_PLATLIB}/mofeas/assets")
endif()

# The TorchScript cascade (classifier + labeller as the verifying planner), only with libtorch.
if(MOFEAS_HAVE_TORCH)
  add_library(mofeas_cascade src/cascade/cascade.cpp src/cascade/scenes.cpp)
  add_library(mofeas::cascade ALIAS mofeas_cascade)
  set_target_properties(mofeas_cascade PROPERTIES EXPORT_NAME cascade OUTPUT_NAME mofeas_cascade)
  target_include_directories(mofeas_cascade PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:include>)
  # `torch` only (not torch_python): no torch.Tensor crosses the Python boundary.
  target_link_libraries(mofeas_cascade PUBLIC mofeas_core torch)
  target_compile_options(mofeas_cascade PRIVATE -Wall -Wextra -Wno-unused-parameter)
endif()

if(MOFEAS_BUILD_PYTHON)
  find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core
    bindings/module.cpp
    bindings/bind_robot.cpp
    bindings/bind_collision.cpp
    bindings/bind_planning.cpp
    bindings/bind_labelling.cpp
    bindings/bind_geometry.cpp
    bindings/bind_io.cpp
    bindings/numpy_convert.cpp
    bindings/scene_convert.cpp
  )
  target_link_libraries(_core PRIVATE mofeas_core)
  if(MOFEAS_HAVE_TORCH)
    target_sources(_core PRIVATE bindings/bind_cascade.cpp)
    target_link_libraries(_core PRIVATE mofeas_cascade)
    target_compile_definitions(_core PRIVATE MOFEAS_HAVE_TORCH=1)
    # Installed as site-packages/mofeas/_core*.so next to site-packages/torch: find libtorch there, so
    # `import mofeas` works even before `import torch`. The build tree keeps torch's absolute path.
    # The build tree gets the same two entries (plus the build's torch, absolute): the automatic build
    # RPATH would carry torch's MKL/CUDA link folders and an empty entry (the current directory).
    set_target_properties(_core PROPERTIES BUILD_WITH_INSTALL_RPATH ON
                                           INSTALL_RPATH "$ORIGIN/../torch/lib;${MOFEAS_TORCH_LIB_DIR}")
  endif()
  install(TARGETS _core LIBRARY DESTINATION mofeas COMPONENT python)

  # The type stub of the just-built module, _core.pyi next to it (and in the wheel, with python/mofeas/py.typed):
  # pybind11-stubgen (pinned in pyproject's build requirements) run on the built file after every build of it;
  # an unnamed C++ type or default in a signature fails the build (cmake/run_stubgen.py).
  execute_process(
    COMMAND ${Python_EXECUTABLE} -c "import importlib.metadata as m; print(m.version('pybind11-stubgen'))"
    OUTPUT_VARIABLE _stubgen_version OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET RESULT_VARIABLE _stubgen_missing)
  if(_stubgen_missing)
    message(FATAL_ERROR "pybind11-stubgen is not installed for ${Python_EXECUTABLE} (it writes mofeas/_core.pyi): "
                        "${Python_EXECUTABLE} -m pip install pybind11-stubgen==3.0.0 (pyproject.toml's build "
                        "requirements), or configure with -DMOFEAS_BUILD_PYTHON=OFF")
  elseif(NOT _stubgen_version VERSION_EQUAL 3.0.0)
    message(WARNING "pybind11-stubgen ${_stubgen_version}: the stubs are pinned to 3.0.0 (pyproject.toml)")
  endif()
  set(_stubgen_torch "")
  if(MOFEAS_HAVE_TORCH)
    set(_stubgen_torch --torch)
  endif()
  add_custom_command(
    OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/_core.pyi
    COMMAND ${Python_EXECUTABLE} ${PROJECT_SOURCE_DIR}/cmake/run_stubgen.py
            --module $<TARGET_FILE:_core> --errors ${PROJECT_SOURCE_DIR}/python/mofeas/errors.py
            --out ${CMAKE_CURRENT_BINARY_DIR}/_core.pyi ${_stubgen_torch}
    DEPENDS _core ${PROJECT_SOURCE_DIR}/cmake/run_stubgen.py ${PROJECT_SOURCE_DIR}/python/mofeas/errors.py
    COMMENT "pybind11-stubgen: _core.pyi"
    VERBATIM)
  add_custom_target(_core_stub ALL DEPENDS ${CMAKE_CURRENT_BINARY_DIR}/_core.pyi)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/_core.pyi DESTINATION mofeas COMPONENT python)
endif()

if(MOFEAS_BUILD_APPS)
  add_executable(mofeas-label apps/mofeas_label.cpp apps/shard_probe.cpp apps/run_report.cpp)
  target_link_libraries(mofeas-label PRIVATE mofeas_core CLI11::CLI11)
  target_compile_options(mofeas-label PRIVATE -Wall -Wextra -Wno-unused-parameter)
  target_compile_definitions(mofeas-label PRIVATE MOFEAS_VERSION="${PROJECT_VERSION}")
  if(MOFEAS_HAVE_TORCH)
    target_link_libraries(mofeas-label PRIVATE mofeas_cascade)  # --cascade
    target_compile_definitions(mofeas-label PRIVATE MOFEAS_HAVE_TORCH=1)
    mofeas_set_torch_rpath(mofeas-label)
    if(MOFEAS_SCRIPTS_TO_PLATLIB)
      # Installed: torch of the same environment first, found from the binary's own place; the build's
      # torch (absolute) only as a fallback.
      set_target_properties(mofeas-label PROPERTIES
        INSTALL_RPATH "$ORIGIN/${MOFEAS_SCRIPTS_TO_PLATLIB}/torch/lib;${MOFEAS_TORCH_LIB_DIR}")
    endif()
  endif()
  if(DEFINED SKBUILD_SCRIPTS_DIR)
    install(TARGETS mofeas-label RUNTIME DESTINATION ${SKBUILD_SCRIPTS_DIR} COMPONENT apps)
  else()
    install(TARGETS mofeas-label RUNTIME DESTINATION bin COMPONENT apps)
  endif()
endif()

# Installation: headers, static libraries and a relocatable CMake package (mofeasConfig.cmake) so that
# other projects can `find_package(mofeas)` and link mofeas::core / mofeas::cascade.
# Component `dev` (pyproject's scikit-build install.components leaves it out of the wheel):
#   cmake --install build/dev --component dev --prefix /opt/mofeas
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
set(MOFEAS_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/mofeas)
set(_mofeas_targets mofeas_core)
if(MOFEAS_HAVE_TORCH)
  list(APPEND _mofeas_targets mofeas_cascade)
endif()
install(TARGETS ${_mofeas_targets} EXPORT mofeasTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY include/mofeas DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT dev
  PATTERN "cascade" EXCLUDE)
if(MOFEAS_HAVE_TORCH)
  install(DIRECTORY include/mofeas/cascade DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/mofeas COMPONENT dev)
endif()
# The Panda description, for installed consumers (MOFEAS_ASSET_DIR / mofeas_ASSET_DIR).
install(DIRECTORY ${PROJECT_SOURCE_DIR}/python/mofeas/assets/panda_description
  DESTINATION ${CMAKE_INSTALL_DATADIR}/mofeas/assets COMPONENT dev)
install(EXPORT mofeasTargets NAMESPACE mofeas:: DESTINATION ${MOFEAS_INSTALL_CMAKEDIR} COMPONENT dev)
set(MOFEAS_CONFIG_HAVE_TORCH ${MOFEAS_HAVE_TORCH})
set(MOFEAS_CONFIG_TORCH_DIR "${Torch_DIR}")
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/mofeasConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/mofeasConfig.cmake
  INSTALL_DESTINATION ${MOFEAS_INSTALL_CMAKEDIR}
  PATH_VARS CMAKE_INSTALL_DATADIR)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/mofeasConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/mofeasConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/mofeasConfigVersion.cmake
  DESTINATION ${MOFEAS_INSTALL_CMAKEDIR} COMPONENT dev)
