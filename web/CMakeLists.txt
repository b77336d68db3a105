# The viewer's web root in the build folder (<build>/web), which `encoder --http` serves by
# default: the page (index.html, viewer.js, decode_worker.js, render_worker.js, scene.js,
# gl_context.js, fapstream.js), three.js from web/node_modules (npm ci, pinned by
# web/package-lock.json; three.module.min.js only), and the WebAssembly decoder (wasm/,
# web/wasm/build-wasm with Debian's emcc). Without emcc or node_modules the target still copies
# the page and says what is missing.
set(FAPSTREAM_WEB_OUT ${CMAKE_BINARY_DIR}/web)
set(page ${CMAKE_CURRENT_SOURCE_DIR}/index.html ${CMAKE_CURRENT_SOURCE_DIR}/viewer.js
    ${CMAKE_CURRENT_SOURCE_DIR}/decode_worker.js ${CMAKE_CURRENT_SOURCE_DIR}/render_worker.js
    ${CMAKE_CURRENT_SOURCE_DIR}/scene.js ${CMAKE_CURRENT_SOURCE_DIR}/gl_context.js
    ${CMAKE_CURRENT_SOURCE_DIR}/fapstream.js)
set(three ${CMAKE_CURRENT_SOURCE_DIR}/node_modules/three)
set(outputs)
foreach(f ${page})
  get_filename_component(name ${f} NAME)
  add_custom_command(OUTPUT ${FAPSTREAM_WEB_OUT}/${name}
                     COMMAND ${CMAKE_COMMAND} -E copy_if_different ${f} ${FAPSTREAM_WEB_OUT}/${name}
                     DEPENDS ${f} VERBATIM)
  list(APPEND outputs ${FAPSTREAM_WEB_OUT}/${name})
endforeach()
if(EXISTS ${three}/build/three.module.min.js)
  # The minified build: half the bytes to fetch and parse before the page's script runs.
  foreach(pair "build/three.module.min.js|three.module.min.js" "LICENSE|LICENSE")
    string(REPLACE "|" ";" pair ${pair})
    list(GET pair 0 from)
    list(GET pair 1 to)
    add_custom_command(OUTPUT ${FAPSTREAM_WEB_OUT}/three/${to}
                       COMMAND ${CMAKE_COMMAND} -E copy_if_different ${three}/${from}
                               ${FAPSTREAM_WEB_OUT}/three/${to}
                       DEPENDS ${three}/${from} VERBATIM)
    list(APPEND outputs ${FAPSTREAM_WEB_OUT}/three/${to})
  endforeach()
else()
  message(STATUS "web: no web/node_modules/three (run scripts/install-deps, or npm ci in web/): "
                 "the viewer page will not load three.js")
endif()
find_program(FAPSTREAM_EMCC emcc)
if(FAPSTREAM_EMCC)
  file(GLOB wasm_deps CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/common/src/*
       ${PROJECT_SOURCE_DIR}/common/include/fapstream/common/*.hpp
       ${PROJECT_SOURCE_DIR}/protocol/src/* ${PROJECT_SOURCE_DIR}/protocol/include/fapstream/protocol/*.hpp
       ${PROJECT_SOURCE_DIR}/decoder/src/deform.cpp ${PROJECT_SOURCE_DIR}/decoder/include/fapstream/decoder/deform.hpp
       ${CMAKE_CURRENT_SOURCE_DIR}/wasm/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/wasm/compat/*)
  add_custom_command(OUTPUT ${FAPSTREAM_WEB_OUT}/wasm/fapstream.mjs ${FAPSTREAM_WEB_OUT}/wasm/fapstream.wasm
                     COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/wasm/build-wasm ${FAPSTREAM_WEB_OUT}/wasm
                             ${CMAKE_BINARY_DIR}/wasm-build
                     DEPENDS ${wasm_deps} ${CMAKE_CURRENT_SOURCE_DIR}/wasm/build-wasm
                     COMMENT "WebAssembly decoder (emcc)" VERBATIM)
  list(APPEND outputs ${FAPSTREAM_WEB_OUT}/wasm/fapstream.mjs)
else()
  message(STATUS "web: no emcc (apt-get install emscripten): the viewer page has no decoder")
endif()
add_custom_target(web ALL DEPENDS ${outputs})

# Installed next to the executables: <prefix>/share/fapstream/web (default_web_root() finds it
# from bin/encoder), so the .deb serves the page with no --web-root.
install(DIRECTORY ${FAPSTREAM_WEB_OUT}/ DESTINATION ${CMAKE_INSTALL_DATADIR}/fapstream/web)
