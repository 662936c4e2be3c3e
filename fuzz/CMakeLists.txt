# One fuzz target per parser of untrusted files, each linked with the lowest layer that holds
# its parser. Seed corpora: tests/fuzz_corpus/<target>/; the corpora the fuzz runs grew,
# merged (libFuzzer -merge=1): tests/fuzz_corpus/merged/<target>.tar.xz. Commands:
# docs/robustness.md.
#   TRAQPOINT_BUILD_FUZZERS=ON (clang): fuzz_<target>, linked with libFuzzer.
#   otherwise, with the tests: replay_<target> (the same target with fuzz/replay_main.cc) and
#   the CTest test fuzz_replay/<target>, which runs both corpora through it. In a
#   TRAQPOINT_SANITIZE build that is ASan + UBSan over every saved input.
set(traqpoint_fuzz_targets pickle:traqpoint_data npy:traqpoint_data
    checkpoint:traqpoint_model model_file:traqpoint_model h5:traqpoint_features
    text:traqpoint_features)
set(merged_dir ${PROJECT_BINARY_DIR}/fuzz_corpus_merged)
foreach(entry ${traqpoint_fuzz_targets})
  string(REPLACE ":" ";" parts ${entry})
  list(GET parts 0 name)
  list(GET parts 1 layer)
  if(TRAQPOINT_BUILD_FUZZERS)
    set(exe fuzz_${name})
    add_executable(${exe} fuzz_${name}.cc)
    target_link_libraries(${exe} PRIVATE ${layer} -fsanitize=fuzzer)
  else()
    set(exe replay_${name})
    add_executable(${exe} fuzz_${name}.cc replay_main.cc)
    target_link_libraries(${exe} PRIVATE ${layer})
  endif()
  target_include_directories(${exe} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  set_target_properties(${exe} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  if(TRAQPOINT_BUILD_FUZZERS)
    continue()
  endif()
  set(corpora ${PROJECT_SOURCE_DIR}/tests/fuzz_corpus/${name})
  set(archive ${PROJECT_SOURCE_DIR}/tests/fuzz_corpus/merged/${name}.tar.xz)
  if(EXISTS ${archive})
    # Unpacked at configure time; a changed archive reconfigures.
    file(REMOVE_RECURSE ${merged_dir}/${name})
    file(ARCHIVE_EXTRACT INPUT ${archive} DESTINATION ${merged_dir})
    set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${archive})
    list(APPEND corpora ${merged_dir}/${name})
  endif()
  add_test(NAME fuzz_replay/${name} COMMAND ${exe} ${corpora})
  if(TRAQPOINT_SANITIZE)
    # libhdf5 1.10.8's own leak on a failed H5Fopen and its huge mallocs from corrupt
    # metadata are third-party findings (docs/robustness.md).
    set_tests_properties(fuzz_replay/${name} PROPERTIES ENVIRONMENT
        "ASAN_OPTIONS=allocator_may_return_null=1;LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp")
  endif()
endforeach()
