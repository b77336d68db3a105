# ctest script (tests/CMakeLists.txt): installs BUILD_DIR into WORK_DIR/prefix, checks the
# installed executables' --version, builds examples/play_fap against the prefix with
# find_package(fapstream), runs it on Xface's joy.fap and checks what it printed. Removes
# WORK_DIR when everything passed; on failure it stays for a look.
cmake_minimum_required(VERSION 3.25)

function(run what)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "${what} failed (${rc}):\n${out}\n${err}")
  endif()
  set(run_out "${out}" PARENT_SCOPE)
endfunction()

set(prefix ${WORK_DIR}/prefix)
file(REMOVE_RECURSE ${WORK_DIR})
run("cmake --install" ${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${prefix} --config ${CONFIG})

foreach(f bin/encoder bin/decoder include/fapstream/decoder/deform.hpp
          include/fapstream/common/fap_file.hpp lib/cmake/fapstream/fapstreamConfig.cmake
          lib/cmake/fapstream/fapstreamConfigVersion.cmake lib/cmake/fapstream/fapstreamTargets.cmake)
  if(NOT EXISTS ${prefix}/${f})
    message(FATAL_ERROR "not installed: ${prefix}/${f}")
  endif()
endforeach()
foreach(exe encoder decoder)
  run("${exe} --version" ${prefix}/bin/${exe} --version)
  if(NOT run_out STREQUAL "${exe} (fapstream) ${VERSION}\n")
    message(FATAL_ERROR "installed ${exe} --version printed '${run_out}'")
  endif()
endforeach()

run("configure examples/play_fap" ${CMAKE_COMMAND} -S ${SOURCE_DIR}/examples/play_fap
    -B ${WORK_DIR}/example -G ${GENERATOR} -DCMAKE_BUILD_TYPE=${CONFIG}
    -DCMAKE_CXX_COMPILER=${CXX} -DCMAKE_PREFIX_PATH=${prefix}
    "-DCMAKE_CXX_FLAGS=${EXTRA_FLAGS}" "-DCMAKE_EXE_LINKER_FLAGS=${EXTRA_FLAGS}")
run("build examples/play_fap" ${CMAKE_COMMAND} --build ${WORK_DIR}/example --config ${CONFIG})
file(GLOB_RECURSE exe ${WORK_DIR}/example/play_fap)
run("play_fap joy.fap" ${exe} ${DATA_DIR}/xface/Faps/joy.fap)

# joy.fap's header says 108 frames at 25 fps; the built-in face has about 20,000 vertices
# (within a few percent); a smile moves the mouth corners by a visible fraction of the eye
# separation, and nothing moves further than the eye separation itself.
if(NOT run_out MATCHES "^frames=108 vertices=([0-9]+) max_move_es0=([0-9.]+)\n$")
  message(FATAL_ERROR "play_fap printed '${run_out}'")
endif()
set(vertices ${CMAKE_MATCH_1})
set(move ${CMAKE_MATCH_2})
if(vertices LESS 19000 OR vertices GREATER 21000)
  message(FATAL_ERROR "play_fap: ${vertices} vertices, expected about 20000")
endif()
if(move LESS 0.02 OR move GREATER 1.0)
  message(FATAL_ERROR "play_fap: largest move ${move} ES0, expected 0.02 .. 1")
endif()
message(STATUS "play_fap: ${run_out}")
file(REMOVE_RECURSE ${WORK_DIR})
