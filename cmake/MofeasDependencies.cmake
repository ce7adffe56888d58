# SPDX-License-Identifier: Apache-2.0
# Finds mofeas' system dependencies (Debian packages) and wraps those without usable targets.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(fcl 0.7 REQUIRED)
find_package(octomap REQUIRED)
find_package(urdfdom REQUIRED)
find_package(Threads REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(Qhull REQUIRED)  # convex hulls of the link meshes (solid fcl::Convex)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)  # SHA-256 of shards and model tensors (libcrypto, as HDF5 links)

# OMPL 1.5.2 ships no imported target, and OMPL_LIBRARIES names unversioned boost libraries
# that only the -dev packages provide; wrap libompl.so ourselves.
find_package(ompl REQUIRED)
if(NOT TARGET ompl::ompl)
  find_library(MOFEAS_OMPL_LIBRARY NAMES ompl HINTS ${OMPL_LIBRARY_DIRS} REQUIRED)
  add_library(ompl::ompl INTERFACE IMPORTED)
  set_target_properties(ompl::ompl PROPERTIES
    INTERFACE_INCLUDE_DIRECTORIES "${OMPL_INCLUDE_DIRS}"
    INTERFACE_LINK_LIBRARIES "${MOFEAS_OMPL_LIBRARY}")
endif()

if(MOFEAS_BUILD_APPS)
  find_package(CLI11 REQUIRED)
endif()

set(MOFEAS_HAVE_TORCH OFF)
if(MOFEAS_WITH_TORCH)
  find_package(Torch CONFIG QUIET)
  if(NOT Torch_FOUND)
    find_package(Python3 COMPONENTS Interpreter QUIET)
    if(Python3_FOUND)
      execute_process(COMMAND ${Python3_EXECUTABLE} -c "import torch.utils; print(torch.utils.cmake_prefix_path)"
                      OUTPUT_VARIABLE _torch_prefix OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
      if(_torch_prefix)
        find_package(Torch CONFIG QUIET PATHS "${_torch_prefix}" NO_DEFAULT_PATH)
      endif()
    endif()
  endif()
  if(Torch_FOUND)
    set(MOFEAS_HAVE_TORCH ON)
  else()
    # No silent feature loss: a build without the cascade is asked for by name, never fallen into.
    message(FATAL_ERROR "mofeas: libtorch not found, so the TorchScript cascade cannot be built. Install the "
            "pinned CPU torch into the build's Python (pip install torch==2.13.0; pip install . does this itself, "
            "torch is a build requirement), or build without the cascade on purpose: "
            "pip install . -C cmake.define.MOFEAS_WITH_TORCH=OFF (CMake: -DMOFEAS_WITH_TORCH=OFF).")
  endif()
endif()

# A binary linked to libtorch inherits odd RUNPATH entries from torch's MKL/CUDA targets: give it exactly
# torch's own lib folder (where libtorch*.so and its bundled libgomp live), in the build and the install.
function(mofeas_set_torch_rpath target)
  set_target_properties(${target} PROPERTIES
    SKIP_BUILD_RPATH OFF
    BUILD_WITH_INSTALL_RPATH ON
    INSTALL_RPATH "${MOFEAS_TORCH_LIB_DIR}")
endfunction()
if(MOFEAS_HAVE_TORCH)
  set(MOFEAS_TORCH_LIB_DIR "${TORCH_INSTALL_PREFIX}/lib")
endif()
