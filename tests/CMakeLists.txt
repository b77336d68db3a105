find_package(GTest REQUIRED)
include(GoogleTest)

# Every temporary file of a test (::testing::TempDir(), mkstemp, the executables' own) goes to
# TMPDIR, which ctest points into the build folder: a test run leaves nothing in /tmp.
set(FAPSTREAM_TEST_TMP ${CMAKE_BINARY_DIR}/test-tmp)
file(MAKE_DIRECTORY ${FAPSTREAM_TEST_TMP})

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
      FAPSTREAM_DATA_DIR="${FAPSTREAM_DATA_DIR}"
      FAPSTREAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
      FAPSTREAM_ENCODER_EXE="$<TARGET_FILE:encoder>"
      FAPSTREAM_DECODER_EXE="$<TARGET_FILE:decoder>")
  if(NOT room STREQUAL "common" AND NOT room STREQUAL "protocol" AND NOT room STREQUAL "websocket")
    add_dependencies(tests_${room} encoder decoder)  # these rooms run the executables
  endif()
  gtest_discover_tests(tests_${room} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
                       PROPERTIES TIMEOUT 300 ENVIRONMENT "TMPDIR=${FAPSTREAM_TEST_TMP}")
endfunction()

fapstream_test_room(common fapstream_common)
fapstream_test_room(protocol fapstream_protocol)
fapstream_test_room(encoder fapstream_encoder TinyGLTF::TinyGLTF)
# The VRoid head may not be copied into the repository (non-commercial licence): its test is
# compiled only where the shared data folder beside the checkout has it.
set(FAPSTREAM_SHARED_VROID "${PROJECT_SOURCE_DIR}/../shared/data/heads/talkinghead-vroid" CACHE PATH
    "Folder with vroid.glb and its decoded twin (optional)")
if(TARGET tests_encoder AND EXISTS "${FAPSTREAM_SHARED_VROID}/vroid.glb")
  target_compile_definitions(tests_encoder PRIVATE FAPSTREAM_SHARED_VROID="${FAPSTREAM_SHARED_VROID}")
endif()
if(TARGET fapstream_render)
  fapstream_test_room(decoder fapstream_decoder fapstream_render)
else()
  fapstream_test_room(decoder fapstream_decoder)
endif()
if(TARGET fapstream_serve)
  fapstream_test_room(serve fapstream_serve fapstream_asio)
endif()
fapstream_test_room(e2e fapstream_protocol)
# The NATS tests (tests/e2e/nats_test.cpp) start Debian's nats-server themselves.
find_program(FAPSTREAM_NATS_SERVER_EXE nats-server PATHS /usr/sbin /usr/bin REQUIRED)
target_compile_definitions(tests_e2e PRIVATE FAPSTREAM_NATS_SERVER="${FAPSTREAM_NATS_SERVER_EXE}")
fapstream_test_room(websocket fapstream_ws_codec fapstream_protocol)

# cmake --install of this build into a prefix under test-tmp/, then examples/play_fap built
# against it with find_package(fapstream) and run on an Xface clip (tests/install_test.cmake).
set(fapstream_example_flags "")
if(FAPSTREAM_SANITIZE)
  set(fapstream_example_flags "-fsanitize=address,undefined -fno-sanitize-recover=undefined")
endif()
add_test(NAME Install.FindPackageExampleBuildsAndPlays
         COMMAND ${CMAKE_COMMAND}
                 -DBUILD_DIR=${CMAKE_BINARY_DIR} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
                 -DWORK_DIR=${FAPSTREAM_TEST_TMP}/install -DDATA_DIR=${FAPSTREAM_DATA_DIR}
                 -DGENERATOR=${CMAKE_GENERATOR} -DCXX=${CMAKE_CXX_COMPILER}
                 -DCONFIG=$<CONFIG> -DVERSION=${PROJECT_VERSION}
                 "-DEXTRA_FLAGS=${fapstream_example_flags}"
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/install_test.cmake)
set_tests_properties(Install.FindPackageExampleBuildsAndPlays PROPERTIES TIMEOUT 600
                     ENVIRONMENT "TMPDIR=${FAPSTREAM_TEST_TMP}")
