cmake_minimum_required(VERSION 3.24)
project(traqpoint LANGUAGES C CXX VERSION 0.1.0)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# Every layer also goes into libtraqpoint.so and the Python module.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

option(TRAQPOINT_BUILD_TESTS "Build the unit tests" ON)
option(TRAQPOINT_BUILD_PYTHON "Build the Python module (needs pybind11-dev, python3-dev)" ON)
option(TRAQPOINT_SANITIZE "Build everything with AddressSanitizer and UBSan (docs/robustness.md)" OFF)
option(TRAQPOINT_BUILD_FUZZERS "Build the libFuzzer targets in fuzz/ (clang; implies TRAQPOINT_SANITIZE)" OFF)
option(TRAQPOINT_USE_PCH "Precompile torch headers (faster builds)" ON)

if(TRAQPOINT_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "TRAQPOINT_BUILD_FUZZERS needs clang: -DCMAKE_CXX_COMPILER=clang++ "
                        "-DCMAKE_C_COMPILER=clang")
  endif()
  set(TRAQPOINT_SANITIZE ON)
  # Coverage for the fuzzers in every object; the fuzz targets link libFuzzer itself.
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
if(TRAQPOINT_SANITIZE)
  # vptr is left out: its checks on objects of the uninstrumented libtorch misfire.
  add_compile_options(-fsanitize=address,undefined -fno-sanitize=vptr
                      -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined -fno-sanitize=vptr)
  # An instrumented libtraqpoint.so cannot be loaded by the system Python or linked by a
  # plain consumer build.
  set(TRAQPOINT_BUILD_PYTHON OFF)
endif()

find_package(Torch REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d flann video videoio)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)
find_package(ZLIB REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(Threads REQUIRED)

# libtorch here is built with OpenMP, and ATen's at::parallel_for is a header template: in a
# translation unit compiled without -fopenmp it runs the whole range on the calling thread.
# Every kernel of ours that uses it (deformable attention, level fusion, pooling, descriptor
# sampling, matching) was serial until session 12. GCC's -fopenmp uses libgomp, the runtime
# libtorch links. The flag goes on every target (and so into the shared precompiled header,
# which GCC only reuses with the same flags). Clang (the fuzzers) is pointed at libgomp too,
# so one process never holds two OpenMP runtimes.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  add_compile_options(-fopenmp)
  add_link_options(-fopenmp)
elseif(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  add_compile_options(-fopenmp=libgomp)
  add_link_options(-fopenmp=libgomp)
endif()

include(GNUInstallDirs)
include(cmake/traqpoint_layer.cmake)

if(TRAQPOINT_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()

add_subdirectory(src/traqpoint)
if(TRAQPOINT_BUILD_PYTHON)
  add_subdirectory(python)
endif()
# The libFuzzer targets, or (with the tests) their corpora replayed as CTest tests.
if(TRAQPOINT_BUILD_FUZZERS OR TRAQPOINT_BUILD_TESTS)
  add_subdirectory(fuzz)
endif()
include(cmake/traqpoint_install.cmake)
