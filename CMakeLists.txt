cmake_minimum_required(VERSION 3.25)
project(craneassist VERSION 0.1.0 LANGUAGES CXX)

# Release by default: the scenario tests run the plant thousands of times faster than
# real time, and Debug builds of Eigen/OctoMap are an order of magnitude slower.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

add_compile_options(-Wall -Wextra -Wpedantic -Wno-deprecated-copy)

# Sanitizer builds (deploy/test.sh --sanitize): `address` is ASan with UBSan, `thread` is
# TSan. Optimised as Release, with line tables for the reports; UBSan stops at its first
# finding, so a test fails on it.
set(CRANEASSIST_SANITIZE "" CACHE STRING "Sanitizer build: address (ASan + UBSan), thread (TSan) or empty")
# UBSan's vptr check is off: Boost.System's error categories live in the g++-built
# libboost_system, whose type information clang's check cannot match, so every
# error_code.message() is reported; a suppression cannot hold where it matters most (it
# needs the symbolizer, which cannot start once descriptors run out: the accept flood test).
if(CRANEASSIST_SANITIZE STREQUAL "address")
  add_compile_options(-fsanitize=address,undefined -fno-sanitize=vptr -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer -g1)
  add_link_options(-fsanitize=address,undefined)
elseif(CRANEASSIST_SANITIZE STREQUAL "thread")
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer -g1)
  add_link_options(-fsanitize=thread)
elseif(NOT CRANEASSIST_SANITIZE STREQUAL "")
  message(FATAL_ERROR "craneassist: CRANEASSIST_SANITIZE must be address, thread or empty, not '${CRANEASSIST_SANITIZE}'")
endif()
# Under a sanitizer the threaded tests (label `threaded`: the service, its control loop, the
# CAN and LiDAR I/O, the API and security suites) run 3-15 times slower, and their timing
# assertions (a loop of 10 Hz, a stop within its deceleration time, a watchdog within its
# limit) cannot hold on two cores: there they are judged by the sanitizer alone. Any report,
# a crash or an escaped exception fails them; a timing miss does not. The Release suite
# judges the timing.
set(CRANEASSIST_REALTIME_TEST_PROPERTIES "")
if(NOT CRANEASSIST_SANITIZE STREQUAL "")
  set(CRANEASSIST_REALTIME_TEST_PROPERTIES PASS_REGULAR_EXPRESSION "Running main"
      FAIL_REGULAR_EXPRESSION "Sanitizer|runtime error:|terminate called|Segmentation fault|Aborted")
endif()

# The libFuzzer targets (fuzz/): clang only; every library gets the fuzzer's coverage
# instrumentation, so that the parsers behind the targets guide it.
option(CRANEASSIST_FUZZ "Build the libFuzzer targets in fuzz/ (clang)" OFF)
if(CRANEASSIST_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "craneassist: CRANEASSIST_FUZZ needs clang (CXX=clang++), not ${CMAKE_CXX_COMPILER_ID}")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(Dependencies)

enable_testing()
include(GoogleTest)

# Every module's headers are included by path from the repository root:
#   #include "control/crane/kinematics.hpp"
set(CRANEASSIST_ROOT ${CMAKE_CURRENT_SOURCE_DIR})

# Modules, in dependency order (a module may only use the ones above it).
add_subdirectory(control/crane)
add_subdirectory(perception)
add_subdirectory(planning)
add_subdirectory(control/mpc)
add_subdirectory(control/assist)
add_subdirectory(control/sim)
add_subdirectory(protocol)
add_subdirectory(record)
add_subdirectory(fleet)
add_subdirectory(server)
add_subdirectory(tests)
if(CRANEASSIST_FUZZ)
  add_subdirectory(fuzz)
endif()

# Unity builds for the libraries (CMAKE_UNITY_BUILD=ON; the sanitizer builds use it, so
# that CI has the time to run them): their sources are compiled a batch at a time, each
# header parsed once per batch. The executables (the tests above all, whose helpers share
# names across files by design) stay one file at a time.
function(craneassist_unity_for_libraries_only dir)
  get_property(targets DIRECTORY ${dir} PROPERTY BUILDSYSTEM_TARGETS)
  foreach(t IN LISTS targets)
    get_target_property(type ${t} TYPE)
    if(type STREQUAL "EXECUTABLE")
      set_target_properties(${t} PROPERTIES UNITY_BUILD OFF)
    endif()
  endforeach()
  get_property(subdirs DIRECTORY ${dir} PROPERTY SUBDIRECTORIES)
  foreach(sub IN LISTS subdirs)
    craneassist_unity_for_libraries_only(${sub})
  endforeach()
endfunction()
if(CMAKE_UNITY_BUILD)
  craneassist_unity_for_libraries_only(${CMAKE_CURRENT_SOURCE_DIR})
endif()

# Installation (an integrator's `cmake --install build`): the executable, the shipped
# configs, scenes, scenarios, web files and protocol schemas under share/craneassist/
# (where `craneassist` looks when it is not run from a checkout), the systemd unit.
include(GNUInstallDirs)
set(CRANEASSIST_SHARE ${CMAKE_INSTALL_DATADIR}/craneassist)
install(DIRECTORY deploy/config/ DESTINATION ${CRANEASSIST_SHARE}/config)
install(DIRECTORY deploy/scenes/ DESTINATION ${CRANEASSIST_SHARE}/scenes)
install(DIRECTORY deploy/scenarios/ DESTINATION ${CRANEASSIST_SHARE}/scenarios)
# The built web files (web/dist/, made by `npx vite build` in web/; deploy/run.sh does it).
install(DIRECTORY web/dist/ DESTINATION ${CRANEASSIST_SHARE}/web OPTIONAL)
install(FILES README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(FILES deploy/craneassist.service DESTINATION lib/systemd/system)
# In the installed tree the web files sit beside config/, not two folders up.
install(CODE "
  set(f \"\$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/${CRANEASSIST_SHARE}/config/server.json\")
  file(READ \"\${f}\" text)
  string(REPLACE \"\\\"web_root\\\": \\\"../../web/dist\\\"\" \"\\\"web_root\\\": \\\"../web\\\"\" text \"\${text}\")
  file(WRITE \"\${f}\" \"\${text}\")
")
