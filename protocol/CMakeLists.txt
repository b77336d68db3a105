file(GLOB FAPSTREAM_PROTOCOL_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(fapstream_protocol STATIC ${FAPSTREAM_PROTOCOL_SRC})
target_include_directories(fapstream_protocol PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                             $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(fapstream_protocol PUBLIC fapstream_common ZLIB::ZLIB)
