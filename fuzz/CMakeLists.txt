# libFuzzer targets (TRAQPOINT_BUILD_FUZZERS=ON, clang): one per parser of untrusted files,
# each linked with the lowest layer that holds its parser. Seed corpora:
# tests/fuzz_corpus/<target>/. Commands: docs/robustness.md.
function(traqpoint_fuzzer name layer)
  add_executable(fuzz_${name} fuzz_${name}.cc)
  target_link_libraries(fuzz_${name} PRIVATE ${layer} -fsanitize=fuzzer)
  target_include_directories(fuzz_${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  set_target_properties(fuzz_${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
endfunction()
traqpoint_fuzzer(pickle traqpoint_data)
traqpoint_fuzzer(npy traqpoint_data)
traqpoint_fuzzer(checkpoint traqpoint_model)
traqpoint_fuzzer(model_file traqpoint_model)
traqpoint_fuzzer(h5 traqpoint_features)
traqpoint_fuzzer(text traqpoint_features)
