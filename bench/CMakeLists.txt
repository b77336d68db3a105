# Each bench/<name>.cpp is one benchmark executable bench_<name>; it prints a table, or JSON
# with --json. bench_extract links the encoder; bench_deform links only the decoder.
# bench_loopback is the machine's own loopback fan-out baseline for scripts/measure-latency: it
# must contain nothing of fapstream, so it links only the C++ standard library and POSIX.
file(GLOB benches CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(src ${benches})
  get_filename_component(name ${src} NAME_WE)
  add_executable(bench_${name} ${src})
  target_compile_definitions(bench_${name} PRIVATE FAPSTREAM_DATA_DIR="${FAPSTREAM_DATA_DIR}")
  if(NOT name STREQUAL "loopback")
    target_link_libraries(bench_${name} PRIVATE fapstream_encoder fapstream_decoder)
  endif()
endforeach()
if(TARGET bench_generalisation)
  target_compile_definitions(bench_generalisation PRIVATE FAPSTREAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
# bench_fanout: N NATS viewers in one process (libnats) against encoder --publish, and the
# direct TCP server at the same N; it runs nats-server and the built encoder itself.
if(TARGET bench_fanout)
  find_program(FAPSTREAM_NATS_SERVER_EXE nats-server PATHS /usr/sbin /usr/bin REQUIRED)
  target_link_libraries(bench_fanout PRIVATE PkgConfig::NATS Threads::Threads)
  target_compile_definitions(bench_fanout PRIVATE FAPSTREAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
      FAPSTREAM_NATS_SERVER="${FAPSTREAM_NATS_SERVER_EXE}" FAPSTREAM_ENCODER_EXE="$<TARGET_FILE:encoder>")
  add_dependencies(bench_fanout encoder)
endif()
# The rate-distortion headline on Face Cap, checked (a few seconds): bench/check_rate_distortion.cmake.
if(FAPSTREAM_TESTS)  # a missing data file fails it, as every test
  add_test(NAME Bench.RateDistortionFaceCap
           COMMAND ${CMAKE_COMMAND} -DBENCH=$<TARGET_FILE:bench_rate_distortion>
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/check_rate_distortion.cmake)
  set_tests_properties(Bench.RateDistortionFaceCap PROPERTIES TIMEOUT 300 LABELS bench)
endif()
