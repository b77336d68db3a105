# ctest Bench.RateDistortionFaceCap (cmake -DBENCH=<bench_rate_distortion> -P this file): runs the
# bench on Face Cap's own animation at the default hold (it exits 1 when a decode is not bit for
# bit the encoder's reconstruction) and checks the headline figures against docs/benchmarks.md
# §5: the encoder's choice at q1 (clip FAT) 63.2 bits/frame at 0.069% ES0, and the blendshape
# baseline coding the rig's eyes and head too (N = 128: 121.5 bits at 0.080%; with the weights
# alone, as before 2026-12-24, 102.1 at 0.076%; N = 255 leaves the eyes' quantisation error),
# and the same baseline coded for real, one packet per frame (N = 128: 124.0 bits, decoded
# again by the bench: its whole bytes cost 1-5 bits a frame over the ideal cost).
cmake_minimum_required(VERSION 3.19)
execute_process(COMMAND "${BENCH}" --inputs facecap --holds 1 --json
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "bench_rate_distortion exited with ${rc}: ${err}")
endif()

# in_range(NAME VALUE LO HI): fails naming the figure when VALUE is outside [LO, HI].
function(in_range name value lo hi)
  if(value LESS lo OR value GREATER hi)
    message(FATAL_ERROR "${name} = ${value}, expected ${lo} .. ${hi}")
  endif()
  message(STATUS "${name} = ${value} (${lo} .. ${hi})")
endfunction()

string(JSON n LENGTH "${out}" rows)
math(EXPR last "${n} - 1")
set(found 0)
foreach(i RANGE ${last})
  string(JSON codec GET "${out}" rows ${i} codec)
  string(JSON q GET "${out}" rows ${i} fap_quant)
  string(JSON hold GET "${out}" rows ${i} hold)
  string(JSON bits GET "${out}" rows ${i} bits_per_frame)
  string(JSON rms GET "${out}" rows ${i} rms_pct_es0)
  if(codec STREQUAL "fapstream" AND q EQUAL 1 AND hold EQUAL 1)
    in_range("fapstream q1 bits/frame" ${bits} 62.5 64.0)
    in_range("fapstream q1 rms % ES0" ${rms} 0.066 0.072)
    math(EXPR found "${found} + 1")
  elseif(codec STREQUAL "blendshape" AND q EQUAL 128)
    in_range("blendshape N=128 bits/frame" ${bits} 118.0 125.0)
    in_range("blendshape N=128 rms % ES0" ${rms} 0.077 0.083)
    math(EXPR found "${found} + 1")
  elseif(codec STREQUAL "blendshape" AND q EQUAL 255)
    in_range("blendshape N=255 rms % ES0" ${rms} 0.008 0.016)
    math(EXPR found "${found} + 1")
  elseif(codec STREQUAL "blendshape-real" AND q EQUAL 128)
    in_range("blendshape coded for real N=128 bits/frame" ${bits} 120.0 128.0)
    set(real128 ${bits})
    math(EXPR found "${found} + 1")
  endif()
  if(codec STREQUAL "blendshape" AND q EQUAL 128)
    set(ideal128 ${bits})
  endif()
endforeach()
if(NOT found EQUAL 4)
  message(FATAL_ERROR "expected 4 checked rows, found ${found}")
endif()
# Whole bytes per frame cost more than the ideal (the ranges above bound by how much).
if(NOT real128 GREATER ideal128)
  message(FATAL_ERROR "blendshape N=128: real ${real128} not above ideal ${ideal128} bits/frame")
endif()
