# libFuzzer targets (clang only): one fuzz_<name> executable per tests/fuzz/<name>.cpp, plus
# fuzz_make_seeds, which writes the seed corpora in corpus/ from the project's own encoders.
# Built by `cmake -DFAPSTREAM_FUZZ=ON` and the aggregate target fuzz_all; run by scripts/fuzz.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "FAPSTREAM_FUZZ needs clang (e.g. -DCMAKE_CXX_COMPILER=clang++-14)")
endif()

# Instrument the libraries the targets reach: coverage for libFuzzer, ASan + UBSan so a bad
# read or an overflow is a crash, not a silent wrong value.
set(FAPSTREAM_FUZZ_FLAGS -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
    -fno-omit-frame-pointer)
foreach(lib fapstream_common fapstream_protocol fapstream_encoder fapstream_ws_codec)
  target_compile_options(${lib} PRIVATE ${FAPSTREAM_FUZZ_FLAGS})
endforeach()

add_custom_target(fuzz_all)
file(GLOB FAPSTREAM_FUZZ_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM FAPSTREAM_FUZZ_SRC ${CMAKE_CURRENT_SOURCE_DIR}/make_seeds.cpp)
foreach(src ${FAPSTREAM_FUZZ_SRC})
  get_filename_component(name ${src} NAME_WE)
  add_executable(fuzz_${name} ${src})
  target_include_directories(fuzz_${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer,address,undefined
                         -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  # The glTF import and the Live Link packet parser live in the encoder library; the rest
  # needs protocol + common.
  if(name STREQUAL "gltf" OR name STREQUAL "livelink_packet")
    target_link_libraries(fuzz_${name} PRIVATE fapstream_encoder)
  elseif(name STREQUAL "websocket")
    target_link_libraries(fuzz_${name} PRIVATE fapstream_ws_codec fapstream_common)
  else()
    target_link_libraries(fuzz_${name} PRIVATE fapstream_protocol)
  endif()
  add_dependencies(fuzz_all fuzz_${name})
endforeach()

# Not a fuzzer: writes the seed files (run by hand, output committed under corpus/).
add_executable(fuzz_make_seeds make_seeds.cpp)
target_compile_options(fuzz_make_seeds PRIVATE ${FAPSTREAM_FUZZ_FLAGS})
target_link_options(fuzz_make_seeds PRIVATE -fsanitize=fuzzer-no-link,address,undefined)
target_include_directories(fuzz_make_seeds PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(fuzz_make_seeds PRIVATE FAPSTREAM_DATA_DIR="${FAPSTREAM_DATA_DIR}"
                           FAPSTREAM_SOURCE_DIR_FOR_SEEDS="${PROJECT_SOURCE_DIR}")
target_link_libraries(fuzz_make_seeds PRIVATE fapstream_encoder fapstream_ws_codec)
add_dependencies(fuzz_all fuzz_make_seeds)
