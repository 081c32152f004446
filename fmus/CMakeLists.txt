# Builds every FMU kind from its folder into a source-code .fmu archive
# (modelDescription.xml, binaries/<platform>/, sources/, documentation/).
find_package(Python3 REQUIRED COMPONENTS Interpreter)

if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|amd64")
  set(FMI2_PLATFORM linux64)
  set(FMI3_PLATFORM x86_64-linux)
elseif(CMAKE_SYSTEM_PROCESSOR MATCHES "aarch64|arm64")
  set(FMI2_PLATFORM aarch64-linux)
  set(FMI3_PLATFORM aarch64-linux)
else()
  set(FMI2_PLATFORM ${CMAKE_SYSTEM_PROCESSOR}-linux)
  set(FMI3_PLATFORM ${CMAKE_SYSTEM_PROCESSOR}-linux)
endif()

set(FMU_COMMON ${CMAKE_CURRENT_SOURCE_DIR}/common)
file(GLOB FMI2_HEADERS ${FMU_COMMON}/fmi2/*.h)
file(GLOB FMI3_HEADERS ${FMU_COMMON}/fmi3/*.h)
set(FMU_OUTPUT_DIR ${CMAKE_BINARY_DIR}/fmu_out CACHE PATH "where the .fmu archives are written")
set(FMU_SANITIZE "" CACHE STRING "sanitizers for a test build, e.g. address,undefined")
set(FMU_KINDS "" CACHE STRING "build only these kinds (;-list); empty builds every kind")

# add_fmu(KIND [DIM NAME=VALUE ...]): one FMU kind = one folder with model.toml, model.h, *.c;
# built twice from the same sources, as FMI 2.0 (<out>/KIND.fmu) and FMI 3.0
# (<out>/fmi3/KIND.fmu): the shared runtime with the API layer of each version
function(add_fmu KIND)
  cmake_parse_arguments(ARG "" "" "DIM" ${ARGN})
  set(src ${CMAKE_CURRENT_SOURCE_DIR}/${KIND})
  if(FMU_KINDS AND NOT KIND IN_LIST FMU_KINDS)
    return()
  endif()
  if(NOT EXISTS ${src}/model.toml)
    message(FATAL_ERROR "fmus/${KIND}/model.toml is missing")
  endif()
  set(gen ${CMAKE_CURRENT_BINARY_DIR}/${KIND}/gen)
  set(dimargs "")
  foreach(d ${ARG_DIM})
    list(APPEND dimargs --dim ${d})
  endforeach()
  file(GLOB model_c ${src}/*.c)
  file(GLOB model_h ${src}/*.h)

  add_custom_command(
    OUTPUT ${gen}/modelDescription.xml ${gen}/model_vars.h ${gen}/${KIND}.md
           ${gen}/model_vars3.h ${gen}/fmi3/modelDescription.xml ${gen}/fmi3/buildDescription.xml
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/codegen.py ${src}/model.toml ${gen} ${dimargs}
    DEPENDS ${src}/model.toml ${CMAKE_CURRENT_SOURCE_DIR}/codegen.py
    COMMENT "Generating the variable tables of ${KIND}")

  # a kind's resources/ folder (e.g. the Network's default network data) goes into the archive
  set(res_cmd "")
  set(res_dir "")
  set(res_files "")
  if(EXISTS ${src}/resources)
    file(GLOB res_files ${src}/resources/*)
    set(res_dir resources)
  endif()

  foreach(v 2 3)
    if(v EQUAL 2)
      set(target ${KIND})
      set(platform ${FMI2_PLATFORM})
      set(headers ${FMI2_HEADERS})
      set(layer ${FMU_COMMON}/fmi2Functions.c)
      set(xml ${gen}/modelDescription.xml)
      set(extra ${gen}/model_vars.h)
      set(fmu ${FMU_OUTPUT_DIR}/${KIND}.fmu)
      set(dest orchestrator/_built)
    else()
      set(target ${KIND}_fmi3)
      set(platform ${FMI3_PLATFORM})
      set(headers ${FMI3_HEADERS})
      set(layer ${FMU_COMMON}/fmi3Functions.c)
      set(xml ${gen}/fmi3/modelDescription.xml)
      set(extra ${gen}/model_vars.h ${gen}/model_vars3.h ${gen}/fmi3/buildDescription.xml)
      set(fmu ${FMU_OUTPUT_DIR}/fmi3/${KIND}.fmu)
      set(dest orchestrator/_built/fmi3)
    endif()
    set(stage ${CMAKE_CURRENT_BINARY_DIR}/${KIND}/stage${v})
    add_library(${target} SHARED ${FMU_COMMON}/runtime.c ${layer} ${model_c} ${extra})
    target_include_directories(${target} PRIVATE ${gen} ${src} ${FMU_COMMON} ${FMU_COMMON}/fmi${v})
    target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Werror)
    target_link_libraries(${target} PRIVATE m)
    set_target_properties(${target} PROPERTIES PREFIX "" OUTPUT_NAME ${KIND} C_STANDARD 99
                                               C_STANDARD_REQUIRED ON C_VISIBILITY_PRESET hidden
                                               LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/${KIND}/lib${v})
    if(FMU_SANITIZE)
      target_compile_options(${target} PRIVATE -fsanitize=${FMU_SANITIZE} -fno-omit-frame-pointer -g)
      target_link_options(${target} PRIVATE -fsanitize=${FMU_SANITIZE})
    endif()
    if(res_dir)
      set(res_cmd COMMAND ${CMAKE_COMMAND} -E copy_directory ${src}/resources ${stage}/resources)
    endif()
    add_custom_command(
      OUTPUT ${fmu}
      COMMAND ${CMAKE_COMMAND} -E rm -rf ${stage}
      COMMAND ${CMAKE_COMMAND} -E make_directory ${stage}/binaries/${platform} ${stage}/sources ${stage}/documentation ${FMU_OUTPUT_DIR}/fmi3
      COMMAND ${CMAKE_COMMAND} -E copy ${xml} ${stage}/modelDescription.xml
      COMMAND ${CMAKE_COMMAND} -E copy $<TARGET_FILE:${target}> ${stage}/binaries/${platform}/
      COMMAND ${CMAKE_COMMAND} -E copy ${FMU_COMMON}/runtime.c ${layer} ${FMU_COMMON}/runtime.h ${FMU_COMMON}/runtime_types.h
              ${headers} ${model_c} ${model_h} ${extra} ${stage}/sources/
      COMMAND ${CMAKE_COMMAND} -E copy ${gen}/${KIND}.md ${stage}/documentation/
      ${res_cmd}
      COMMAND ${CMAKE_COMMAND} -E chdir ${stage} ${CMAKE_COMMAND} -E tar cf ${fmu} --format=zip modelDescription.xml binaries sources documentation ${res_dir}
      DEPENDS ${target} ${xml} ${extra} ${gen}/${KIND}.md ${FMU_COMMON}/runtime.h ${FMU_COMMON}/runtime_types.h ${res_files}
      COMMENT "Packing ${KIND}.fmu (FMI ${v}.0)")
    add_custom_target(${target}_pack ALL DEPENDS ${fmu})
    install(FILES ${fmu} DESTINATION ${dest})
  endforeach()
endfunction()

add_fmu(SynchronousGenerator)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/InverterGenerator/model.toml)
  add_fmu(InverterGenerator)
endif()
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/Network/model.toml)
  add_fmu(Network)
endif()
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/Supervisor/model.toml)
  add_fmu(Supervisor)
endif()

# The compiled co-simulation core (fmus/core/): one shared library that is the engine of
# Master(engine="compiled") and the binary of every system FMU.  It goes beside the FMUs
# (mgcore.so) with its sources (mgcore_src/, shipped in source-code system FMUs).
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/core/mgcore_sources.txt)
  set(CORE_SRC ${CMAKE_CURRENT_SOURCE_DIR}/core)
  # the library's sources: the one list, core/mgcore_sources.txt (the Python side reads it too)
  file(STRINGS ${CORE_SRC}/mgcore_sources.txt CORE_NAMES REGEX "^[^#]")
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CORE_SRC}/mgcore_sources.txt)
  list(TRANSFORM CORE_NAMES PREPEND ${CORE_SRC}/ OUTPUT_VARIABLE CORE_SOURCES)
  set(CORE_SHIPPED ${CORE_SOURCES} ${CORE_SRC}/mgcore_sources.txt ${CORE_SRC}/mgcore.h
      ${CORE_SRC}/mgcore_impl.h ${CORE_SRC}/mgcore_run.c ${CORE_SRC}/README.md ${FMI2_HEADERS}
      ${FMI3_HEADERS})
  add_library(mgcore SHARED ${CORE_SOURCES})
  target_include_directories(mgcore PRIVATE ${CORE_SRC} ${FMU_COMMON}/fmi2 ${FMU_COMMON}/fmi3)
  target_compile_options(mgcore PRIVATE -Wall -Wextra -Wpedantic -Werror)
  target_link_libraries(mgcore PRIVATE ${CMAKE_DL_LIBS})
  set_target_properties(mgcore PROPERTIES PREFIX "" SUFFIX ".so" C_STANDARD 99
                                          C_STANDARD_REQUIRED ON C_VISIBILITY_PRESET hidden)
  if(FMU_SANITIZE)
    target_compile_options(mgcore PRIVATE -fsanitize=${FMU_SANITIZE} -fno-omit-frame-pointer -g)
    target_link_options(mgcore PRIVATE -fsanitize=${FMU_SANITIZE})
  endif()
  add_custom_command(TARGET mgcore POST_BUILD
    COMMAND ${CMAKE_COMMAND} -E make_directory ${FMU_OUTPUT_DIR}/mgcore_src
    COMMAND ${CMAKE_COMMAND} -E copy $<TARGET_FILE:mgcore> ${FMU_OUTPUT_DIR}/
    COMMAND ${CMAKE_COMMAND} -E copy ${CORE_SHIPPED} ${FMU_OUTPUT_DIR}/mgcore_src/
    COMMENT "Copying the core beside the FMUs")
  install(TARGETS mgcore LIBRARY DESTINATION orchestrator/_built)
  install(FILES ${CORE_SHIPPED} DESTINATION orchestrator/_built/mgcore_src)
endif()
