# The `traqpoint` Python module (pybind11), linked to libtraqpoint.so. Tests run with the
# system interpreter /usr/bin/python3, whose numpy comes from Debian's python3-numpy.
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(WARNING "pybind11 not found (apt install pybind11-dev python3-dev): "
                  "the Python module is not built")
  return()
endif()

pybind11_add_module(traqpoint_python traqpoint_module.cc)
target_link_libraries(traqpoint_python PRIVATE traqpoint_shared)
target_include_directories(traqpoint_python PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_compile_options(traqpoint_python PRIVATE -Wall -Wextra -Wno-unused-parameter)
set(TRAQPOINT_PYTHON_INSTALL_DIR lib/python3/dist-packages CACHE STRING
    "Install folder of the Python module, relative to the prefix")
file(RELATIVE_PATH traqpoint_py_to_lib /p/${TRAQPOINT_PYTHON_INSTALL_DIR}
     /p/${CMAKE_INSTALL_LIBDIR})
set_target_properties(traqpoint_python PROPERTIES
    OUTPUT_NAME traqpoint
    LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python
    INSTALL_RPATH "$ORIGIN/${traqpoint_py_to_lib}")
install(TARGETS traqpoint_python LIBRARY DESTINATION ${TRAQPOINT_PYTHON_INSTALL_DIR})

if(TRAQPOINT_BUILD_TESTS)
  add_test(NAME python/traqpoint
           COMMAND ${Python_EXECUTABLE} -m unittest -v test_traqpoint
           WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(python/traqpoint PROPERTIES
      ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;TRAQPOINT_BIN=${PROJECT_BINARY_DIR}/bin/traqpoint;TRAQPOINT_QUIET=1")
endif()
