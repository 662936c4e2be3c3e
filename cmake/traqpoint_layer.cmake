# One library target per layer folder. Sources are globbed so that adding a file needs no
# CMake edit: <folder>/*.cc (except *_test.cc) form traqpoint_<layer>; <folder>/*_test.cc
# form the test binary <layer>_tests, whose cases register with CTest as <layer>/<Suite>.<Case>.
#
#   traqpoint_layer(<layer> [TORCH] DEPS <targets...>)
#
# TORCH marks a layer whose sources include torch headers; they share one precompiled header.
function(traqpoint_layer layer)
  cmake_parse_arguments(ARG "TORCH" "" "DEPS" ${ARGN})
  set(dir ${CMAKE_CURRENT_SOURCE_DIR}/${layer})
  file(GLOB srcs CONFIGURE_DEPENDS ${dir}/*.cc)
  file(GLOB tests CONFIGURE_DEPENDS ${dir}/*_test.cc)
  if(tests)
    list(REMOVE_ITEM srcs ${tests})
  endif()
  set(target traqpoint_${layer})
  if(srcs)
    add_library(${target} STATIC ${srcs})
    target_include_directories(${target} PUBLIC ${PROJECT_SOURCE_DIR}/src)
    target_link_libraries(${target} PUBLIC ${ARG_DEPS})
    target_compile_options(${target} PRIVATE -Wall -Wextra -Wno-unused-parameter)
    if(ARG_TORCH AND TRAQPOINT_USE_PCH)
      if(TARGET traqpoint_torch_pch)
        target_precompile_headers(${target} REUSE_FROM traqpoint_torch_pch)
      endif()
    endif()
  else()
    add_library(${target} INTERFACE)
    target_include_directories(${target} INTERFACE ${PROJECT_SOURCE_DIR}/src)
    target_link_libraries(${target} INTERFACE ${ARG_DEPS})
  endif()
  if(TRAQPOINT_BUILD_TESTS AND tests)
    add_executable(${layer}_tests ${tests})
    target_link_libraries(${layer}_tests PRIVATE ${target} GTest::gtest GTest::gtest_main
                          GTest::gmock)
    target_compile_definitions(${layer}_tests PRIVATE
        TRAQPOINT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
        TRAQPOINT_BINARY_DIR="${PROJECT_BINARY_DIR}"
        TRAQPOINT_BIN="${PROJECT_BINARY_DIR}/bin/traqpoint")
    if(ARG_TORCH AND TRAQPOINT_USE_PCH AND TARGET traqpoint_torch_pch)
      target_precompile_headers(${layer}_tests REUSE_FROM traqpoint_torch_pch)
      # The shared PCH is built -fPIC (it serves the libraries); GCC ignores a PCH built with
      # other code-model flags, so the test objects are -fPIC too rather than -fPIE.
      set_target_properties(${layer}_tests PROPERTIES POSITION_INDEPENDENT_CODE OFF)
      target_compile_options(${layer}_tests PRIVATE -fPIC)
    endif()
    gtest_discover_tests(${layer}_tests TEST_PREFIX "${layer}/" DISCOVERY_MODE PRE_TEST
                         DISCOVERY_TIMEOUT 60)
  endif()
endfunction()
