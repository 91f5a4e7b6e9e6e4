# libFuzzer targets over every parser of untrusted input (fuzz/README.md). Built only with
# -DCRANEASSIST_FUZZ=ON and clang, normally in deploy/test.sh --sanitize's ASan build.
#
# Each target has two CTests:
#   fuzz.NAME.regressions  every input in fuzz/regressions/NAME/ (a crash once found) and
#                          the seed corpus fuzz/corpus/NAME/, run once each;
#   fuzz.NAME              fuzzing for CRANEASSIST_FUZZ_SECONDS from the seeds (label fuzz);
#                          new inputs go to the build tree, never into the repository.
set(CRANEASSIST_FUZZ_SECONDS 60 CACHE STRING "Seconds each fuzz.NAME test fuzzes")

function(craneassist_fuzz_target name max_len)
  add_executable(${name} ${name}.cpp)
  target_include_directories(${name} PRIVATE ${CRANEASSIST_ROOT})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_compile_definitions(${name} PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
  set(corpus ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  set(regressions ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/work/${name})
  add_test(NAME fuzz.${name}.regressions
           COMMAND sh -c "files=$(find '${corpus}' '${regressions}' -type f 2>/dev/null); [ -n \"$files\" ] || { echo 'no inputs'; exit 1; }; exec '$<TARGET_FILE:${name}>' $files")
  add_test(NAME fuzz.${name}
           COMMAND $<TARGET_FILE:${name}> -max_total_time=${CRANEASSIST_FUZZ_SECONDS} -print_final_stats=1
                   -timeout=10 -rss_limit_mb=2048 -max_len=${max_len}
                   ${CMAKE_CURRENT_BINARY_DIR}/work/${name} ${corpus})
  set_tests_properties(fuzz.${name} PROPERTIES LABELS fuzz TIMEOUT 600)
endfunction()

craneassist_fuzz_target(fuzz_client_message 4096 protocol)
craneassist_fuzz_target(fuzz_can_frame 16 craneassist_can)
craneassist_fuzz_target(fuzz_livox_sdk1 1500 craneassist_lidar_io)
craneassist_fuzz_target(fuzz_livox_sdk2 1500 craneassist_lidar_io)
craneassist_fuzz_target(fuzz_config_json 32768 craneassist_server craneassist_can crane_sim assist mpc perception crane_model)
craneassist_fuzz_target(fuzz_point_cloud 8192 perception)

# The seed writer for the LiDAR targets (run by hand: see its head).
add_executable(make_lidar_seeds make_lidar_seeds.cpp)
target_link_libraries(make_lidar_seeds PRIVATE craneassist_lidar)
