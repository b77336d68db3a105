cmake_minimum_required(VERSION 3.25)
project(fapstream VERSION 0.1.0 DESCRIPTION "MPEG-4 face animation codec" LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "" FORCE)
endif()

option(FAPSTREAM_TESTS "Build the GoogleTest suites" ON)
option(FAPSTREAM_BENCH "Build the benchmarks in bench/" ON)
option(FAPSTREAM_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(FAPSTREAM_FUZZ "Build libFuzzer targets (clang only)" OFF)
option(FAPSTREAM_WEB "Build the viewer's web root (<build>/web: page, three.js, the WASM decoder with emcc)" ON)
option(FAPSTREAM_WERROR "Warnings are errors (scripts/test turns it on; off for users' builds)" OFF)
set(FAPSTREAM_DATA_DIR "${PROJECT_SOURCE_DIR}/data" CACHE PATH
    "Folder with the test and benchmark data (xface/, threejs-facecap/, livelinkface-csv/, mpeg4/...)")

include(GNUInstallDirs)
add_compile_options(-Wall -Wextra)
if(FAPSTREAM_WERROR)
  add_compile_options(-Werror)
  # GCC 12 at -O3 (Release) reports -Wrestrict false positives inside libstdc++'s
  # operator+(const char*, std::string&&) (GCC bug 105329): a warning, not an error.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    add_compile_options(-Wno-error=restrict)
  endif()
endif()
if(FAPSTREAM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  # GCC 12 reports -Wmaybe-uninitialized false positives inside libstdc++ (std::function in
  # <regex>) when ASan instrumentation is on; the plain build keeps the warning as an error.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    add_compile_options(-Wno-maybe-uninitialized)
  endif()
  # clang 14's -fsanitize=function (part of "undefined") fails on C++20 coroutines ("Cannot
  # represent a difference across sections", the serving core); GCC has no such check either.
  # (scripts/test keeps GCC for this build: clang 14 + libstdc++ 12 report a false
  # alloc-dealloc-mismatch in std::stable_sort's temporary buffer.)
  if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    add_compile_options(-fno-sanitize=function)
  endif()
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Threads REQUIRED)
find_package(ZLIB REQUIRED)
find_package(glm REQUIRED)
find_package(CLI11 REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(glfw3 REQUIRED)
find_package(OpenGL REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET stb)
# nats.c through pkg-config: Debian 12's cnats CMake config names a static libnats_static.a that
# libnats-dev does not ship. Linked only by the nats rooms (fapstream_nats, fapstream_client_nats).
pkg_check_modules(NATS REQUIRED IMPORTED_TARGET libnats)
find_path(ASIO_INCLUDE_DIR asio.hpp REQUIRED)

# Standalone Asio, header-only: linked only by the transport code (encoder serve, decoder client).
add_library(fapstream_asio INTERFACE)
set_target_properties(fapstream_asio PROPERTIES EXPORT_NAME asio)
target_include_directories(fapstream_asio SYSTEM INTERFACE $<BUILD_INTERFACE:${ASIO_INCLUDE_DIR}>)
target_compile_definitions(fapstream_asio INTERFACE ASIO_STANDALONE ASIO_NO_DEPRECATED)
# Asio looks for clang's coroutines in libc++'s <experimental/coroutine> only; clang 14 with
# libstdc++ 12 has C++20 <coroutine> (Asio then finds ASIO_HAS_STD_COROUTINE itself).
target_compile_definitions(fapstream_asio INTERFACE $<$<CXX_COMPILER_ID:Clang>:ASIO_HAS_CO_AWAIT=1>)
target_link_libraries(fapstream_asio INTERFACE Threads::Threads)

add_subdirectory(common)
add_subdirectory(protocol)
add_subdirectory(encoder)
add_subdirectory(decoder)
if(FAPSTREAM_WEB)
  add_subdirectory(web ${CMAKE_BINARY_DIR}/web-cmake)  # the web root itself is <build>/web
endif()
include(cmake/install.cmake)
if(FAPSTREAM_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(FAPSTREAM_BENCH)
  add_subdirectory(bench)
endif()
if(FAPSTREAM_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
