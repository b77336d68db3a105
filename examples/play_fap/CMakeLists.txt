# A program of someone else's that plays fapstream animations in its own renderer: built against
# an installed fapstream (cmake -DCMAKE_PREFIX_PATH=<prefix>), never inside the fapstream tree.
cmake_minimum_required(VERSION 3.25)
project(play_fap LANGUAGES CXX)

find_package(fapstream 0.1 REQUIRED)

add_executable(play_fap main.cpp)
target_compile_features(play_fap PRIVATE cxx_std_20)
target_link_libraries(play_fap PRIVATE fapstream::decoder)
