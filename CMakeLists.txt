cmake_minimum_required(VERSION 3.18)
project(mgcosim_fmus LANGUAGES C)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
add_subdirectory(fmus)
# the scenarios ship inside the package (mgcosim reproduce uses them)
install(DIRECTORY ${CMAKE_SOURCE_DIR}/scenarios/ DESTINATION orchestrator/scenarios
        FILES_MATCHING PATTERN "*.toml" PATTERN "*.md")
# the FMU sources ship too: orchestrator.cosim.fmubuild compiles FMUs sized for another
# feeder from them (codegen.py, model.toml, C sources, the Network's default resource)
install(DIRECTORY ${CMAKE_SOURCE_DIR}/fmus/ DESTINATION orchestrator/_built/src
        FILES_MATCHING PATTERN "*.c" PATTERN "*.h" PATTERN "*.toml" PATTERN "codegen.py"
        PATTERN "resources/*")
