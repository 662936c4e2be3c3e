# `cmake --install build [--prefix DIR]`: libtraqpoint.so with its public headers and an
# exported CMake package (find_package(TraqPoint) -> target TraqPoint::traqpoint), the
# `traqpoint` binary, the shipped model, and the Python module when it is built.
#
#   <prefix>/include/traqpoint/...                    traqpoint.h and the headers it includes
#   <prefix>/<libdir>/libtraqpoint.so
#   <prefix>/<libdir>/cmake/TraqPoint/                TraqPointConfig.cmake, targets, version
#   <prefix>/bin/traqpoint
#   <prefix>/share/traqpoint/models/traqpoint-s.tqp   what `--model auto` loads
#   <prefix>/lib/python3/dist-packages/traqpoint...so (TRAQPOINT_PYTHON_INSTALL_DIR)
include(CMakePackageConfigHelpers)

set(TRAQPOINT_CMAKE_INSTALL_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/TraqPoint)

install(TARGETS traqpoint_shared EXPORT TraqPointTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS traqpoint RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# The public header and what it includes (all torch-free).
set(traqpoint_public_headers
    traqpoint.h
    features/types.h features/extractor.h features/matcher.h features/feature2d.h
    features/pipeline.h features/h5io.h features/refine.h
    util/runtime.h)
foreach(h ${traqpoint_public_headers})
  get_filename_component(d ${h} DIRECTORY)
  install(FILES ${PROJECT_SOURCE_DIR}/src/traqpoint/${h}
          DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/traqpoint/${d})
endforeach()

if(EXISTS ${PROJECT_SOURCE_DIR}/models/traqpoint-s.tqp)
  install(FILES ${PROJECT_SOURCE_DIR}/models/traqpoint-s.tqp
          DESTINATION ${CMAKE_INSTALL_DATADIR}/traqpoint/models)
endif()

install(EXPORT TraqPointTargets NAMESPACE TraqPoint::
        DESTINATION ${TRAQPOINT_CMAKE_INSTALL_DIR})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/TraqPointConfig.cmake.in
    ${PROJECT_BINARY_DIR}/TraqPointConfig.cmake
    INSTALL_DESTINATION ${TRAQPOINT_CMAKE_INSTALL_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/TraqPointConfigVersion.cmake
    VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/TraqPointConfig.cmake
              ${PROJECT_BINARY_DIR}/TraqPointConfigVersion.cmake
        DESTINATION ${TRAQPOINT_CMAKE_INSTALL_DIR})
