file(GLOB FAPSTREAM_COMMON_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(fapstream_common STATIC ${FAPSTREAM_COMMON_SRC})
target_include_directories(fapstream_common PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                             $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_definitions(fapstream_common PUBLIC FAPSTREAM_VERSION="${PROJECT_VERSION}"
                           GLM_FORCE_XYZW_ONLY GLM_ENABLE_EXPERIMENTAL)
target_link_libraries(fapstream_common PUBLIC glm::glm ZLIB::ZLIB)
