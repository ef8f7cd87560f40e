# smoothik._core (C++17, nanobind, Eigen), built by scikit-build-core (pyproject.toml).
cmake_minimum_required(VERSION 3.18)
project(smoothik_core LANGUAGES NONE)

# Shipped models: a wheel carries them to <prefix>/share/smoothik/models (see
# smoothik.robot._models_dir); an editable install reads models/ of the clone.
if(DEFINED SKBUILD_DATA_DIR AND NOT SKBUILD_STATE STREQUAL "editable")
  install(FILES models/chain15.urdf models/human22.urdf
          DESTINATION "${SKBUILD_DATA_DIR}/share/smoothik/models")
endif()
if(SKBUILD_STATE STREQUAL "editable")
  # The clone on sys.path by a plain .pth entry, searched after PYTHONPATH like any path.
  file(WRITE "${CMAKE_CURRENT_BINARY_DIR}/smoothik-clone.pth" "${CMAKE_CURRENT_SOURCE_DIR}\n")
  install(FILES "${CMAKE_CURRENT_BINARY_DIR}/smoothik-clone.pth" DESTINATION .)
endif()

# A machine without a C++ compiler still gets a working (pure-Python) install: smoothik.core
# then warns once and runs the Python reference implementation.
include(CheckLanguage)
check_language(CXX)
if(NOT CMAKE_CXX_COMPILER OR DEFINED ENV{SMOOTHIK_NO_COMPILE})
  message(WARNING "smoothik: no C++ compiler found: installing without the compiled core "
                  "(smoothik._core); the Python reference implementation will run, slower.")
  return()
endif()
enable_language(CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 COMPONENTS Interpreter Development.Module NumPy REQUIRED)

# nanobind and Eigen come from the build requirements (pyproject.toml): ask the interpreter
# that runs the build where they are, so an isolated build env works as well as a venv.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
find_package(nanobind CONFIG REQUIRED)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import importlib.metadata as m, pathlib; d = m.distribution('cmeel-eigen'); print(next(pathlib.Path(d.locate_file(f)).parent for f in d.files if f.name == 'Eigen3Config.cmake'))"
  OUTPUT_VARIABLE Eigen3_DIR OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
find_package(Eigen3 3.4 CONFIG REQUIRED)
# coal's C++ library, the one the coal Python module runs (libcoal, its exact version pinned in
# pyproject.toml for the build and the run): capsule and cylinder observers are measured through
# it (src/core/coal_shapes.cpp).  Its CMake config brings the definitions its headers need.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import importlib.metadata as m, pathlib; d = m.distribution('libcoal'); print(next(pathlib.Path(d.locate_file(f)).parent for f in d.files if f.name == 'coalConfig.cmake'))"
  OUTPUT_VARIABLE coal_DIR OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
# Its dependencies (Boost's headers and libraries, octomap) sit in the same cmeel prefix.
get_filename_component(smoothik_cmeel_prefix "${coal_DIR}/../../.." ABSOLUTE)
list(APPEND CMAKE_PREFIX_PATH "${smoothik_cmeel_prefix}")
find_package(coal CONFIG REQUIRED)

# NOMINSIZE: nanobind would compile the module with -Os, which makes Eigen several times slower.
nanobind_add_module(_core NB_STATIC NOMINSIZE
  src/core/module.cpp
  src/core/hierarchy.cpp
  src/core/dual_qp.cpp
  src/core/selfcollision.cpp
  src/core/task_rows.cpp
  src/core/limits.cpp
  src/core/obstacles.cpp
  src/core/guard.cpp
  src/core/correction.cpp
  src/core/promotion.cpp
  src/core/coal_shapes.cpp)
# NumPy's headers: the kernels make their result arrays by NumPy's C API (numpy_out.hpp).
target_link_libraries(_core PRIVATE Eigen3::Eigen Python::NumPy coal::coal)
# libcoal.so is found where the coal Python module has loaded it already (smoothik.core imports
# coal first: the same SONAME), or beside site-packages: cmeel.prefix/lib of a wheel install and
# of the environment this build installs into.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c "import sysconfig; print(sysconfig.get_paths()['platlib'])"
  OUTPUT_VARIABLE smoothik_platlib OUTPUT_STRIP_TRAILING_WHITESPACE)
set_target_properties(_core PROPERTIES
  BUILD_RPATH "${smoothik_platlib}/cmeel.prefix/lib"
  INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib")
target_include_directories(_core PRIVATE src/core)
# The same results on every machine of this kind: no -march=native, no fast-math.
target_compile_options(_core PRIVATE -Wall -Wextra)
# The kernels that repeat NumPy's arithmetic bit for bit (self-collision, obstacles, task rows,
# joint bounds, coal placements): no multiply-add contraction the source does not write.
set_source_files_properties(src/core/selfcollision.cpp src/core/obstacles.cpp src/core/task_rows.cpp src/core/limits.cpp
                            src/core/coal_shapes.cpp
                            PROPERTIES COMPILE_OPTIONS -ffp-contract=off)

if(SKBUILD_STATE STREQUAL "editable")
  # In place, next to the clone's sources (what the .pth above puts on sys.path).
  set_target_properties(_core PROPERTIES LIBRARY_OUTPUT_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}/smoothik")
elseif(DEFINED SKBUILD_PLATLIB_DIR)
  install(TARGETS _core LIBRARY DESTINATION smoothik)
else()
  # A plain CMake build of a work tree (cmake -B build && cmake --build build): in place too.
  set_target_properties(_core PROPERTIES LIBRARY_OUTPUT_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}/smoothik")
endif()
