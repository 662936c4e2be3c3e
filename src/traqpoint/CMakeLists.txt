# Layers, bottom to top. A layer may include only the layers listed in its DEPS.
#   util      logging, checks, progress, atomic files, JSON, threads (torch-free)
#   geometry  cameras, poses, projection, visibility, relative-pose metrics (torch-free, Eigen)
#   data      readers (npz/h5/MegaDepth/ScanNet/KITTI/TUM/COLMAP), sequences, scene generator
#   model     the TraqPoint network in libtorch, configs, presets, model files
#   features  extraction (TraqPoint + OpenCV baselines), matching, HDF5 interchange
#   train     stage 1 and stage 2 training
#   eval      benchmarks: pose, homography, VO, SfM, localisation, ablation, report
#   cli       the `traqpoint` binary: one file per subcommand, options only

# One shared precompiled header for every torch-facing target (compiled once).
if(TRAQPOINT_USE_PCH)
  add_library(traqpoint_torch_pch STATIC ${CMAKE_CURRENT_SOURCE_DIR}/util/pch_stub.cpp)
  target_link_libraries(traqpoint_torch_pch PUBLIC ${TORCH_LIBRARIES})
  target_include_directories(traqpoint_torch_pch PUBLIC ${PROJECT_SOURCE_DIR}/src)
  target_compile_options(traqpoint_torch_pch PRIVATE -Wall -Wextra -Wno-unused-parameter)
  target_precompile_headers(traqpoint_torch_pch PRIVATE <torch/torch.h> <opencv2/core.hpp>
                            <nlohmann/json.hpp> <vector> <string> <memory>)
  target_include_directories(traqpoint_torch_pch PRIVATE ${OpenCV_INCLUDE_DIRS})
endif()

traqpoint_layer(util DEPS nlohmann_json::nlohmann_json Threads::Threads ${TORCH_LIBRARIES}
                ${OpenCV_LIBS})
traqpoint_layer(geometry DEPS traqpoint_util Eigen3::Eigen ${OpenCV_LIBS})
traqpoint_layer(data DEPS traqpoint_geometry PkgConfig::LIBZIP ZLIB::ZLIB ${HDF5_C_LIBRARIES}
                hdf5::hdf5)
traqpoint_layer(model TORCH DEPS traqpoint_util ${TORCH_LIBRARIES})
traqpoint_layer(features TORCH DEPS traqpoint_model traqpoint_data ${OpenCV_LIBS})
traqpoint_layer(train TORCH DEPS traqpoint_features traqpoint_data)
traqpoint_layer(eval TORCH DEPS traqpoint_features traqpoint_data SQLite::SQLite3)

# Build-tree fallback of `--model auto` (after the install locations; model/model_file.h).
target_compile_definitions(traqpoint_model PRIVATE
    TRAQPOINT_SOURCE_MODEL_DIR="${PROJECT_SOURCE_DIR}/models")

# libtraqpoint.so: every layer in one shared library. It is what other projects link
# (TraqPoint::traqpoint after find_package, public header traqpoint/traqpoint.h) and what the
# Python module loads. Its interface is torch-free: consumers need OpenCV's headers only.
add_library(traqpoint_shared SHARED ${CMAKE_CURRENT_SOURCE_DIR}/traqpoint.cc)
set(traqpoint_all_layers traqpoint_eval traqpoint_train traqpoint_features traqpoint_model
    traqpoint_data traqpoint_geometry traqpoint_util)
set(traqpoint_whole_archive -Wl,--whole-archive)
foreach(layer ${traqpoint_all_layers})
  list(APPEND traqpoint_whole_archive $<TARGET_FILE:${layer}>)
endforeach()
list(APPEND traqpoint_whole_archive -Wl,--no-whole-archive)
# Every object of every layer goes in (whole archive); the layer targets then bring their
# own dependencies (libtorch, OpenCV, HDF5, libzip, SQLite) and include paths.
target_link_libraries(traqpoint_shared
    PUBLIC opencv_core opencv_features2d
    PRIVATE ${traqpoint_whole_archive} ${traqpoint_all_layers})
target_include_directories(traqpoint_shared PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_definitions(traqpoint_shared PRIVATE
    TRAQPOINT_VERSION_STRING="${PROJECT_VERSION}")
target_compile_options(traqpoint_shared PRIVATE -Wall -Wextra -Wno-unused-parameter)
set_target_properties(traqpoint_shared PROPERTIES
    OUTPUT_NAME traqpoint EXPORT_NAME traqpoint
    VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
    LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/lib)
add_library(TraqPoint::traqpoint ALIAS traqpoint_shared)

file(GLOB cli_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cc)
add_executable(traqpoint ${cli_srcs})
target_link_libraries(traqpoint PRIVATE traqpoint_eval traqpoint_train traqpoint_features
                      CLI11::CLI11)
target_compile_options(traqpoint PRIVATE -Wall -Wextra -Wno-unused-parameter)
set_target_properties(traqpoint PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)

# End-to-end tests of the binary (tests/*_test.cc), run against bin/traqpoint.
if(TRAQPOINT_BUILD_TESTS)
  file(GLOB e2e_tests CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/*_test.cc)
  if(e2e_tests)
    add_executable(e2e_tests ${e2e_tests})
    target_link_libraries(e2e_tests PRIVATE traqpoint_features GTest::gtest GTest::gtest_main)
    target_compile_definitions(e2e_tests PRIVATE
        TRAQPOINT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
        TRAQPOINT_BIN="${PROJECT_BINARY_DIR}/bin/traqpoint")
    add_dependencies(e2e_tests traqpoint)
    # The e2e tests share scratch folders under /tmp (e.g. a generated scene several training
    # tests reuse): one lock keeps them from running concurrently under ctest -j.
    # Listing the tests loads libtorch; on a loaded machine that exceeds CMake's default 5 s.
    gtest_discover_tests(e2e_tests TEST_PREFIX "e2e/" DISCOVERY_MODE PRE_TEST
                         DISCOVERY_TIMEOUT 60 PROPERTIES RESOURCE_LOCK traqpoint_e2e_tmp)
  endif()
endif()

# Installs into a fresh prefix and builds a find_package(TraqPoint) project against it.
if(TRAQPOINT_BUILD_TESTS AND NOT TRAQPOINT_SANITIZE)
  add_test(NAME install/consumer
           COMMAND bash ${PROJECT_SOURCE_DIR}/tests/consumer/run.sh ${PROJECT_BINARY_DIR}
                   ${PROJECT_BINARY_DIR}/consumer_test)
endif()
