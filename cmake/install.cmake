# cmake --install: the executables, the static libraries with their public headers, and a CMake
# package (fapstream::common, protocol, decoder, client, render, encoder, serve) for
# find_package(fapstream). CPack makes a .deb of the same tree (cpack -G DEB in the build folder).
include(CMakePackageConfigHelpers)

set(fapstream_libs fapstream_asio)
foreach(lib common protocol decoder client render encoder serve)
  if(TARGET fapstream_${lib})
    set_target_properties(fapstream_${lib} PROPERTIES EXPORT_NAME ${lib})
    list(APPEND fapstream_libs fapstream_${lib})
  endif()
endforeach()

install(TARGETS encoder decoder RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(TARGETS ${fapstream_libs} EXPORT fapstreamTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
foreach(dir common protocol encoder decoder)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/${dir}/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
endforeach()

set(fapstream_cmake_dir ${CMAKE_INSTALL_LIBDIR}/cmake/fapstream)
install(EXPORT fapstreamTargets NAMESPACE fapstream:: DESTINATION ${fapstream_cmake_dir})
configure_package_config_file(${CMAKE_CURRENT_LIST_DIR}/fapstreamConfig.cmake.in
                              ${CMAKE_CURRENT_BINARY_DIR}/fapstreamConfig.cmake
                              INSTALL_DESTINATION ${fapstream_cmake_dir})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/fapstreamConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/fapstreamConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/fapstreamConfigVersion.cmake
        DESTINATION ${fapstream_cmake_dir})
install(FILES ${PROJECT_SOURCE_DIR}/README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})

# One Debian package with all of it. Runtime libraries come from dpkg-shlibdeps; what the
# headers and the CMake package need to compile against is recommended, not required, so the
# executables install on a machine without development packages.
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME fapstream)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "${PROJECT_DESCRIPTION}")
set(CPACK_PACKAGE_CONTACT "fapstream maintainers <fapstream@localhost>")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_STRIP_FILES ON)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION graphics)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS
    "libglm-dev, zlib1g-dev, libtinygltf-dev, libmeshoptimizer-dev, libdraco-dev, libstb-dev, libglfw3-dev, libgl-dev, pkg-config, cmake")
include(CPack)
