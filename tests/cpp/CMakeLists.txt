# SPDX-License-Identifier: Apache-2.0
find_package(GTest REQUIRED)
include(GoogleTest)

function(mofeas_add_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE mofeas_core GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    MOFEAS_TEST_ASSET_DIR="${PROJECT_SOURCE_DIR}/python/mofeas/assets"
    MOFEAS_TEST_TMP_DIR="${CMAKE_CURRENT_BINARY_DIR}/tmp")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

mofeas_add_test(test_robot test_robot.cpp)
mofeas_add_test(test_planning test_planning.cpp)
mofeas_add_test(test_io test_io.cpp)
target_include_directories(test_io SYSTEM PRIVATE ${HDF5_C_INCLUDE_DIRS})
target_link_libraries(test_io PRIVATE ${HDF5_C_LIBRARIES})
mofeas_add_test(test_labelling test_labelling.cpp)
mofeas_add_test(test_collision test_collision.cpp)
mofeas_add_test(test_geometry test_geometry.cpp)
mofeas_add_test(test_units test_units.cpp)
mofeas_add_test(test_plan_in_scene test_plan_in_scene.cpp)
# White-box tests of the early-out's building blocks (sphere covers, distance field).
target_include_directories(test_collision PRIVATE ${PROJECT_SOURCE_DIR}/cpp/src)
# The cascade needs libtorch; without it the test binary still builds and every test skips with a reason.
# Its model-based tests use small untrained models that Python exports (the cascade_test_models fixture,
# which needs the interpreter mofeas is installed into); without one they skip with the reason.
add_executable(test_cascade test_cascade.cpp)
target_link_libraries(test_cascade PRIVATE mofeas_core GTest::gtest_main)
target_compile_definitions(test_cascade PRIVATE MOFEAS_TEST_TMP_DIR="${CMAKE_CURRENT_BINARY_DIR}/tmp")
target_include_directories(test_cascade PRIVATE ${PROJECT_SOURCE_DIR}/cpp/src)
set(_cascade_fixture "")
if(MOFEAS_HAVE_TORCH)
  target_link_libraries(test_cascade PRIVATE mofeas_cascade)
  target_compile_definitions(test_cascade PRIVATE MOFEAS_HAVE_TORCH=1)
  mofeas_set_torch_rpath(test_cascade)
  find_package(Python3 COMPONENTS Interpreter QUIET)
  if(Python3_FOUND)
    set(_models "${CMAKE_CURRENT_BINARY_DIR}/tmp/models")
    # The exporter is test-only code (tests/python/toys/models.py), found through sys.argv[2].
    add_test(NAME cascade_test_models
             COMMAND ${Python3_EXECUTABLE} -c
                     "import pathlib, sys; sys.path.insert(0, sys.argv[2]); from toys.models import export_untrained; d = pathlib.Path(sys.argv[1]); d.mkdir(parents=True, exist_ok=True); [export_untrained(f, d / (f + '.ts'), seed=3) for f in ('nnet', 'conv3d')]"
                     ${_models} ${PROJECT_SOURCE_DIR}/tests/python)
    set_tests_properties(cascade_test_models PROPERTIES FIXTURES_SETUP cascade_models TIMEOUT 300)
    target_compile_definitions(test_cascade PRIVATE MOFEAS_TEST_MODEL_DIR="${_models}")
    set(_cascade_fixture PROPERTIES FIXTURES_REQUIRED cascade_models)
  endif()
endif()
gtest_discover_tests(test_cascade DISCOVERY_TIMEOUT 60 ${_cascade_fixture})
