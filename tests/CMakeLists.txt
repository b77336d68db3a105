find_package(GTest REQUIRED)
include(GoogleTest)

# One test executable per room; each links only its room's library (the decoder's tests never
# link the encoder). Files in tests/<room>/ are picked up automatically.
function(fapstream_test_room room)
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${room}/*.cpp)
  if(NOT srcs)
    return()
  endif()
  add_executable(tests_${room} ${srcs})
  target_link_libraries(tests_${room} PRIVATE ${ARGN} GTest::gtest GTest::gtest_main)
  target_include_directories(tests_${room} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(tests_${room} PRIVATE
      FAPSTREAM_SHARED_DIR="${FAPSTREAM_SHARED_DIR}"
      FAPSTREAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
      FAPSTREAM_ENCODER_EXE="$<TARGET_FILE:encoder>"
      FAPSTREAM_DECODER_EXE="$<TARGET_FILE:decoder>")
  if(NOT room STREQUAL "common" AND NOT room STREQUAL "protocol")
    add_dependencies(tests_${room} encoder decoder)  # these rooms run the executables
  endif()
  gtest_discover_tests(tests_${room} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
                       PROPERTIES TIMEOUT 300)
endfunction()

fapstream_test_room(common fapstream_common)
fapstream_test_room(protocol fapstream_protocol)
fapstream_test_room(encoder fapstream_encoder TinyGLTF::TinyGLTF)
if(TARGET fapstream_render)
  fapstream_test_room(decoder fapstream_decoder fapstream_render)
else()
  fapstream_test_room(decoder fapstream_decoder)
endif()
fapstream_test_room(e2e fapstream_protocol)
