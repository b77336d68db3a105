# fapstream_decoder: deformation, dumps, client. fapstream_render: GLFW + OpenGL only.
file(GLOB FAPSTREAM_DECODER_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(fapstream_decoder STATIC ${FAPSTREAM_DECODER_SRC})
target_include_directories(fapstream_decoder PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                             $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(fapstream_decoder PUBLIC fapstream_protocol PRIVATE PkgConfig::STB Threads::Threads)

file(GLOB FAPSTREAM_CLIENT_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/client/*.cpp)
if(FAPSTREAM_CLIENT_SRC)
  add_library(fapstream_client STATIC ${FAPSTREAM_CLIENT_SRC})
  target_include_directories(fapstream_client PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                             $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(fapstream_client PUBLIC fapstream_decoder PRIVATE fapstream_asio)
endif()

# fapstream_client_nats: `decoder --subscribe` (client/nats/), the only decoder code linking libnats.
file(GLOB FAPSTREAM_CLIENT_NATS_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/client/nats/*.cpp)
add_library(fapstream_client_nats STATIC ${FAPSTREAM_CLIENT_NATS_SRC})
target_include_directories(fapstream_client_nats PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(fapstream_client_nats PUBLIC fapstream_decoder PRIVATE fapstream_asio PkgConfig::NATS)

file(GLOB FAPSTREAM_RENDER_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/render/*.cpp)
if(FAPSTREAM_RENDER_SRC)
  add_library(fapstream_render STATIC ${FAPSTREAM_RENDER_SRC})
  target_include_directories(fapstream_render PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                             $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_compile_definitions(fapstream_render PRIVATE GL_GLEXT_PROTOTYPES)
  target_link_libraries(fapstream_render PUBLIC fapstream_decoder PRIVATE glfw OpenGL::GL)
endif()

add_executable(decoder main.cpp)
target_link_libraries(decoder PRIVATE fapstream_decoder CLI11::CLI11)
foreach(lib fapstream_client fapstream_client_nats fapstream_render)
  if(TARGET ${lib})
    target_link_libraries(decoder PRIVATE ${lib})
  endif()
endforeach()
