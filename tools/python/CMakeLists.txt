# The Python package advice_blocks (pybind11): built when pybind11 and Python's headers are found
# (Debian: pybind11-dev, python3-dev; numpy at run time). Importable from the build tree
# (PYTHONPATH=build/python) and installed by `cmake --install` into BLOCKS_PYTHON_INSTALL_DIR.
option(BLOCKS_PYTHON "Build the Python package advice_blocks when pybind11 is found" ON)
# CI sets this, so that a missing package fails the build instead of silently skipping the Python tests.
option(BLOCKS_REQUIRE_PYTHON "Fail when the Python package cannot be built" OFF)
if(BLOCKS_REQUIRE_PYTHON)
  set(blocks_python_missing FATAL_ERROR)
else()
  set(blocks_python_missing STATUS)
endif()
if(NOT BLOCKS_PYTHON)
  return()
endif()
# Debian's interpreter, whose packages (numpy, pytest) serve it; another python3 first on PATH would
# build a module that interpreter cannot load.
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python 3.9 COMPONENTS Interpreter Development.Module)
if(NOT Python_FOUND)
  message(${blocks_python_missing} "advice_blocks Python package: off (no Python development files: apt-get install python3-dev)")
  return()
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 2.6 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(${blocks_python_missing} "advice_blocks Python package: off (no pybind11: apt-get install pybind11-dev)")
  return()
endif()
message(STATUS "advice_blocks Python package: on (${Python_EXECUTABLE})")

include(GNUInstallDirs)
set(BLOCKS_PYTHON_PACKAGE_DIR ${PROJECT_BINARY_DIR}/python/advice_blocks)
# NO_EXTRAS: without pybind11's link-time optimization, which took 6 of the module's 16 s to build
# for a layer that only converts and calls.
pybind11_add_module(advice_blocks_core MODULE NO_EXTRAS module.cpp)
set_target_properties(advice_blocks_core PROPERTIES OUTPUT_NAME _core LIBRARY_OUTPUT_DIRECTORY ${BLOCKS_PYTHON_PACKAGE_DIR})
target_link_libraries(advice_blocks_core PRIVATE blocks_experiments blocks_media blocks_common blocks_agent blocks_render blocks_sim blocks_learn blocks_warnings)
# pybind11's own headers trip -Wshadow; they are not this project's code.
target_compile_options(advice_blocks_core PRIVATE -Wno-shadow)

set(BLOCKS_PYTHON_SOURCES advice_blocks/__init__.py advice_blocks/env.py advice_blocks/spaces.py advice_blocks/vector.py
    advice_blocks/_core.pyi advice_blocks/py.typed)
foreach(f IN LISTS BLOCKS_PYTHON_SOURCES)
  configure_file(${f} ${PROJECT_BINARY_DIR}/python/${f} COPYONLY)
endforeach()
configure_file(advice_blocks/_version.py.in ${PROJECT_BINARY_DIR}/python/advice_blocks/_version.py @ONLY)

# Where `cmake --install` puts the package: Debian's layout under the prefix (PREFIX/lib/python3/dist-packages).
set(BLOCKS_PYTHON_INSTALL_DIR "${CMAKE_INSTALL_LIBDIR}/python3/dist-packages" CACHE STRING
    "Install directory of the advice_blocks package, relative to the prefix")
install(TARGETS advice_blocks_core LIBRARY DESTINATION ${BLOCKS_PYTHON_INSTALL_DIR}/advice_blocks)
install(FILES ${BLOCKS_PYTHON_SOURCES} ${PROJECT_BINARY_DIR}/python/advice_blocks/_version.py
        DESTINATION ${BLOCKS_PYTHON_INSTALL_DIR}/advice_blocks)
# For the tests (tests/CMakeLists.txt): which interpreter runs pytest on the package.
set_property(GLOBAL PROPERTY BLOCKS_PYTHON_EXECUTABLE ${Python_EXECUTABLE})
