# SPDX-License-Identifier: Apache-2.0
# A stand-alone project that embeds the mofeas cascade through its installed CMake package only:
#   cmake -S examples/embed_cascade -B build/embed -DCMAKE_PREFIX_PATH=<mofeas install prefix>
cmake_minimum_required(VERSION 3.22)
project(embed_cascade LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(mofeas 0.1 REQUIRED COMPONENTS cascade)

add_executable(embed_cascade embed_cascade.cpp)
target_link_libraries(embed_cascade PRIVATE mofeas::cascade)
# libtorch lives in the pip torch package: point the binary's RUNPATH at it (and nothing else).
set_target_properties(embed_cascade PROPERTIES BUILD_WITH_INSTALL_RPATH ON INSTALL_RPATH "${mofeas_TORCH_LIB_DIR}")
