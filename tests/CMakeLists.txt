# Cross-module tests: the craneassist command line as a user runs it.
set(CLI $<TARGET_FILE:craneassist>)
set(DATA ${CRANEASSIST_ROOT}/tests/data)
set(SCENARIOS ${CRANEASSIST_ROOT}/deploy/scenarios)

foreach(sub "" scenario bench)
  set(name cli.help${sub})
  add_test(NAME ${name} COMMAND ${CLI} ${sub} --help)
  set_tests_properties(${name} PROPERTIES PASS_REGULAR_EXPRESSION "Usage:|USAGE:|Options:|OPTIONS:")
endforeach()

add_test(NAME cli.scenario_prints_result_json
         COMMAND ${CLI} scenario ${SCENARIOS}/sway_free_single_pull_mpc_off.json --trace ${CMAKE_CURRENT_BINARY_DIR}/trace.csv)
set_tests_properties(cli.scenario_prints_result_json PROPERTIES
  PASS_REGULAR_EXPRESSION "\"name\":\"sway_free_single_pull_mpc_off\",\"outcome\":\"timeout\"")

add_test(NAME cli.scenario_bad_field_is_named COMMAND ${CLI} scenario ${DATA}/scenario_negative_duration.json)
set_tests_properties(cli.scenario_bad_field_is_named PROPERTIES
  PASS_REGULAR_EXPRESSION "error: .*scenario.duration")

add_test(NAME cli.scenario_broken_json_names_the_line COMMAND ${CLI} scenario ${DATA}/scenario_broken_json.json)
set_tests_properties(cli.scenario_broken_json_names_the_line PROPERTIES
  PASS_REGULAR_EXPRESSION "error: .*invalid JSON.*line 3")

add_test(NAME cli.scenario_missing_file COMMAND ${CLI} scenario ${DATA}/does_not_exist.json)
set_tests_properties(cli.scenario_missing_file PROPERTIES WILL_FAIL TRUE)

add_test(NAME cli.bench_model_json COMMAND ${CLI} bench model --json)
set_tests_properties(cli.bench_model_json PROPERTIES LABELS bench)
set_tests_properties(cli.bench_model_json PROPERTIES
  PASS_REGULAR_EXPRESSION "\"model_jacobian_ns\": [0-9.]+")

add_test(NAME cli.helpedf COMMAND ${CLI} edf --help)
set_tests_properties(cli.helpedf PROPERTIES PASS_REGULAR_EXPRESSION "--occupied")

# One occupied cell: the queries sit on cell centres 5 and 10 cells away (exact).
add_test(NAME cli.edf_prints_one_distance_per_query
         COMMAND ${CLI} edf --occupied ${DATA}/edf_single_point.txt --resolution 0.1 --query ${DATA}/edf_queries.txt)
set_tests_properties(cli.edf_prints_one_distance_per_query PROPERTIES
  PASS_REGULAR_EXPRESSION "^0\\.500000\n1\\.000000\n$")

add_test(NAME cli.edf_bad_line_is_named
         COMMAND ${CLI} edf --occupied ${DATA}/edf_bad_points.txt --resolution 0.1)
set_tests_properties(cli.edf_bad_line_is_named PROPERTIES PASS_REGULAR_EXPRESSION "edf_bad_points.txt:2")

add_test(NAME cli.helpcoverage COMMAND ${CLI} coverage --help)
set_tests_properties(cli.helpcoverage PROPERTIES PASS_REGULAR_EXPRESSION "--svg.*--json")

# The fitted sensors of the shipped crane.json (two Avias on the column, one pitched down
# for the ground, one on the column top pitched up along the boom) know about a fifth of
# the reachable link volume from the start pose and nearly all of it after one slew; one
# Avia alone a tenth and about 70 %; with the Mid-360 on the boom that crane.json describes
# but does not fit, 80 % from the start pose. The README's coverage table states these
# figures.
add_test(NAME cli.coverage_json_after_a_slew_knows_more
         COMMAND ${CLI} coverage --json --samples 3000 --slew-rate 1.5 --svg ${CMAKE_CURRENT_BINARY_DIR}/coverage.svg)
set_tests_properties(cli.coverage_json_after_a_slew_knows_more PROPERTIES
  PASS_REGULAR_EXPRESSION "\"after_slew\":\{[^}]*\"known_fraction\":0\.9[5-9][0-9]*[^}]*\}.*\"sensors\":\\[\"column_avia_left \\(avia\\)\",\"column_avia_top \\(avia\\)\"\\],\"start\":\{[^}]*\"known_fraction\":0\.[12]")
add_test(NAME cli.coverage_with_the_boom_mid360_knows_most
         COMMAND ${CLI} coverage --json --samples 3000 --slew-rate 1.5 --mounts column_avia_left,column_avia_top,boom_mid360)
set_tests_properties(cli.coverage_with_the_boom_mid360_knows_most PROPERTIES
  PASS_REGULAR_EXPRESSION "\"after_slew\":\{[^}]*\"known_fraction\":0\.9[5-9][0-9]*[^}]*\}.*\"sensors\":\\[\"column_avia_left \\(avia\\)\",\"column_avia_top \\(avia\\)\",\"boom_mid360 \\(mid360\\)\"\\],\"start\":\{[^}]*\"known_fraction\":0\.[6-9]")
add_test(NAME cli.coverage_single_avia_knows_less
         COMMAND ${CLI} coverage --json --samples 3000 --slew-rate 1.5 --mounts column_avia_left)
set_tests_properties(cli.coverage_single_avia_knows_less PROPERTIES
  PASS_REGULAR_EXPRESSION "\"after_slew\":\{[^}]*\"known_fraction\":0\.[6-8][0-9]*[^}]*\}.*\"sensors\":\\[\"column_avia_left \\(avia\\)\"\\],\"start\":\{[^}]*\"known_fraction\":0\.[01]")
add_test(NAME cli.coverage_unknown_mount_is_named COMMAND ${CLI} coverage --mounts column_avia_left,roof_lidar)
set_tests_properties(cli.coverage_unknown_mount_is_named PROPERTIES
  PASS_REGULAR_EXPRESSION "--mounts: \"roof_lidar\" is not one of the crane's mounts \\(column_avia_left, column_avia_top, boom_mid360\\)")

add_test(NAME cli.helpplan COMMAND ${CLI} plan --help)
set_tests_properties(cli.helpplan PROPERTIES PASS_REGULAR_EXPRESSION "--goal")

# A budget the search never reaches (it ends on its iteration limits): the same reference on
# a loaded machine and in the sanitizer builds.
add_test(NAME cli.plan_prints_a_reference
         COMMAND ${CLI} plan --scene ${CRANEASSIST_ROOT}/deploy/scenes/yard_tall_obstacle.json
                 --start "0 0.6 -1.6 0.5 0 0 0" --goal "4.5 4.0 1.5 0.0" --time-budget 60)
set_tests_properties(cli.plan_prints_a_reference PROPERTIES
  PASS_REGULAR_EXPRESSION "^\\{\"ok\":true,\"duration\":[0-9.]+,\"planning_time\":[0-9.e-]+,\"min_clearance\":[0-9.]+.*\"reference\":\\{")

add_test(NAME cli.plan_out_of_reach_is_goal_unreachable
         COMMAND ${CLI} plan --scene ${CRANEASSIST_ROOT}/deploy/scenes/yard_open.json
                 --start "0 0.6 -1.6 0.5 0 0 0" --goal "14 0 1.5 0")
set_tests_properties(cli.plan_out_of_reach_is_goal_unreachable PROPERTIES
  PASS_REGULAR_EXPRESSION "\"ok\":false,\"error\":\\{\"code\":\"goal_unreachable\"")

add_test(NAME cli.plan_bad_start_is_named
         COMMAND ${CLI} plan --scene ${CRANEASSIST_ROOT}/deploy/scenes/yard_open.json --start "0 0.6 x" --goal "5 0 1 0")
set_tests_properties(cli.plan_bad_start_is_named PROPERTIES PASS_REGULAR_EXPRESSION "error: --start: 'x' is not a number")

# --plot draws the sway and clearance panels (the paper's figures) as SVG.
add_test(NAME cli.scenario_plot_svg
         COMMAND sh -c "$<TARGET_FILE:craneassist> scenario ${SCENARIOS}/sway_free_single_pull_mpc_off.json --plot ${CMAKE_CURRENT_BINARY_DIR}/single.svg > /dev/null && grep -c '<polyline' ${CMAKE_CURRENT_BINARY_DIR}/single.svg")
set_tests_properties(cli.scenario_plot_svg PROPERTIES PASS_REGULAR_EXPRESSION "(^|\n)5\n$")

# --config-dir reads the run's configuration from another folder: one without an MPC file
# is named.
add_test(NAME cli.scenario_config_dir_missing_file_is_named
         COMMAND ${CLI} scenario ${SCENARIOS}/sway_free_single_pull.json --config-dir ${CRANEASSIST_ROOT}/deploy/scenes)
set_tests_properties(cli.scenario_config_dir_missing_file_is_named PROPERTIES
                     PASS_REGULAR_EXPRESSION "deploy/scenes/perception.json")

# The paper's experiments as shipped scenarios, judged on the true geometry.
add_executable(paper_scenarios_test paper_scenarios_test.cpp)
target_link_libraries(paper_scenarios_test PRIVATE crane_sim GTest::gtest_main)
target_compile_definitions(paper_scenarios_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
# Two at a time: the scenario runner bounds every solve by its iteration caps, not by the
# wall clock (RunOptions::wall_clock_budgets), so a run ends the same under any load.
gtest_discover_tests(paper_scenarios_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS scenario)

# The joystick modes in closed loop (operator timelines built in the test).
add_executable(joystick_scenarios_test joystick_scenarios_test.cpp)
target_link_libraries(joystick_scenarios_test PRIVATE crane_sim GTest::gtest_main)
target_compile_definitions(joystick_scenarios_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
gtest_discover_tests(joystick_scenarios_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS scenario)

# The supervisor's watchdogs in closed loop: the shipped watchdog_* scenarios.
add_executable(watchdog_scenarios_test watchdog_scenarios_test.cpp)
target_link_libraries(watchdog_scenarios_test PRIVATE crane_sim GTest::gtest_main)
target_compile_definitions(watchdog_scenarios_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
gtest_discover_tests(watchdog_scenarios_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS scenario)

# The observed-space scenarios, each checked against its row in deploy/scenarios/README.md.
add_executable(observed_space_scenarios_test observed_space_scenarios_test.cpp)
target_link_libraries(observed_space_scenarios_test PRIVATE crane_sim GTest::gtest_main)
target_compile_definitions(observed_space_scenarios_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
gtest_discover_tests(observed_space_scenarios_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS scenario)

# The WebSocket API against the simulated crane, through real sockets (tests/api_session_test.cpp, api_record_test.cpp, api_motion_test.cpp, ...).
# One at a time: each test runs the service's control loop in real time on the two cores.
add_executable(api_test ws_test_client.cpp api_session_test.cpp api_record_test.cpp api_motion_test.cpp api_fault_test.cpp api_crane_test.cpp api_process_test.cpp)
target_link_libraries(api_test PRIVATE craneassist_server craneassist_machine GTest::gtest_main Boost::system Threads::Threads)
target_compile_definitions(api_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}" CRANEASSIST_BIN="$<TARGET_FILE:craneassist>")
add_dependencies(api_test craneassist)  # api_process_test runs the binary
gtest_discover_tests(api_test DISCOVERY_TIMEOUT 60 PROPERTIES RUN_SERIAL TRUE TIMEOUT 300 LABELS threaded ${CRANEASSIST_REALTIME_TEST_PROPERTIES})

# `craneassist can-dump` / `can-sim` as a user runs them. This machine's kernel has no
# AF_CAN: opening any interface fails, which must be a clear message and exit code 1 (on a
# kernel with SocketCAN the same tests see "no such device" for the made-up name). The
# exit code is echoed so that one expression checks it with the message.
foreach(sub can-dump can-sim)
  add_test(NAME cli.help${sub} COMMAND ${CLI} ${sub} --help)
  set_tests_properties(cli.help${sub} PROPERTIES PASS_REGULAR_EXPRESSION "--interface")
endforeach()
add_test(NAME cli.can_sim_help_lists_the_keys COMMAND ${CLI} can-sim --help)
set_tests_properties(cli.can_sim_help_lists_the_keys PROPERTIES
  PASS_REGULAR_EXPRESSION "a / d  slew - / \\+.*space  toggle enable.*q      quit")

add_test(NAME cli.can_dump_unopenable_interface_exits_1
         COMMAND sh -c "\"$0\" can-dump --interface nosuchcan0 --count 1; echo \"exit=$?\"" ${CLI})
set_tests_properties(cli.can_dump_unopenable_interface_exits_1 PROPERTIES
  PASS_REGULAR_EXPRESSION "craneassist can-dump: error: cannot open CAN interface \"nosuchcan0\": [^\n]+\nexit=1\n")

# `machine-sim` (the simulated machine for the crane backend on a desk): the same for its bus.
add_test(NAME cli.helpmachine-sim COMMAND ${CLI} machine-sim --help)
set_tests_properties(cli.helpmachine-sim PROPERTIES PASS_REGULAR_EXPRESSION "--interface.*--scene.*--first-address")
add_test(NAME cli.machine_sim_unopenable_interface_exits_1
         COMMAND sh -c "\"$0\" machine-sim --interface nosuchcan0 --seconds 1; echo \"exit=$?\"" ${CLI})
set_tests_properties(cli.machine_sim_unopenable_interface_exits_1 PROPERTIES
  PASS_REGULAR_EXPRESSION "craneassist machine-sim: error: cannot open CAN interface \"nosuchcan0\": [^\n]+\nexit=1\n")
add_test(NAME cli.machine_sim_bad_address_is_named
         COMMAND sh -c "\"$0\" machine-sim --first-address 127.0.0.300 --seconds 1; echo \"exit=$?\"" ${CLI})
set_tests_properties(cli.machine_sim_bad_address_is_named PROPERTIES
  PASS_REGULAR_EXPRESSION "craneassist machine-sim: error: [^\n]*127.0.0.300[^\n]*\nexit=2\n")

add_test(NAME cli.can_sim_unopenable_interface_exits_1
         COMMAND sh -c "\"$0\" can-sim --interface nosuchcan0 --script \"$1\"; echo \"exit=$?\"" ${CLI}
                 ${DATA}/can_sim_script.json)
set_tests_properties(cli.can_sim_unopenable_interface_exits_1 PROPERTIES
  PASS_REGULAR_EXPRESSION "craneassist can-sim: error: cannot open CAN interface \"nosuchcan0\": [^\n]+\nexit=1\n")

add_test(NAME cli.can_dump_bad_config_is_named
         COMMAND sh -c "\"$0\" can-dump --config \"$1\" --interface nosuchcan0; echo \"exit=$?\"" ${CLI}
                 ${DATA}/can_bad_sign.json)
set_tests_properties(cli.can_dump_bad_config_is_named PROPERTIES
  PASS_REGULAR_EXPRESSION "craneassist can-dump: error: [^\n]*can_bad_sign\\.json: can\\.joystick\\.functions\\.arm\\.sign: must be 1 or -1\nexit=2\n")

add_test(NAME cli.can_sim_bad_script_is_named
         COMMAND sh -c "\"$0\" can-sim --script \"$1\" --interface nosuchcan0; echo \"exit=$?\"" ${CLI}
                 ${DATA}/can_sim_bad_script.json)
set_tests_properties(cli.can_sim_bad_script_is_named PROPERTIES
  PASS_REGULAR_EXPRESSION "can_sim_bad_script\\.json: script\\[1\\]\\.functions\\[1\\]: \\(boom\\) must be in \\[-1, 1\\] \\(got 1\\.5\\)\nexit=2\n")

add_test(NAME cli.can_sim_needs_script_or_keyboard
         COMMAND sh -c "\"$0\" can-sim --interface nosuchcan0; echo \"exit=$?\"" ${CLI})
set_tests_properties(cli.can_sim_needs_script_or_keyboard PROPERTIES
  PASS_REGULAR_EXPRESSION "give exactly one of --script FILE and --keyboard\nexit=2\n")

# `bench plan --check`: the planner's machine-independent targets (success rate, ratio
# against OMPL in the same run, clearance on the exact geometry) in every CI run; exit 1
# when one is missed. 15-30 s on 2 vCPUs.
add_test(NAME bench.plan_check COMMAND ${CLI} bench plan --check)
set_tests_properties(bench.plan_check PROPERTIES RUN_SERIAL TRUE TIMEOUT 300 LABELS bench
  PASS_REGULAR_EXPRESSION "every machine-independent target met")

# `bench lidar --check`: the Livox driver against the simulated device on loopback at the
# Avia's rate: connected, no packet lost, no gap in the time stamps. About 10 s, alone.
add_test(NAME bench.lidar_check COMMAND ${CLI} bench lidar --seconds 5 --check)
set_tests_properties(bench.lidar_check PROPERTIES RUN_SERIAL TRUE TIMEOUT 120 LABELS bench
  PASS_REGULAR_EXPRESSION "every machine-independent target met")

# `bench fleet --check` (issue 19): 20 cranes' telemetry to a local mosquitto for 12 s with
# a broker restart half-way; no event missing or dropped. Skipped without mosquitto.
if(EXISTS /usr/sbin/mosquitto)
  add_test(NAME bench.fleet_check COMMAND ${CLI} bench fleet --seconds 12 --check)
  set_tests_properties(bench.fleet_check PROPERTIES RUN_SERIAL TRUE TIMEOUT 120 LABELS bench
    PASS_REGULAR_EXPRESSION "every machine-independent target met")
endif()

# `lidar-sim` and `lidar-dump` as an integrator runs them: the simulated Avia (the shipped
# crane's first LiDAR in the shipped yard) found, started and streaming at its rate with
# nothing lost or dropped, through the real UDP code.
add_test(NAME lidar.sim_and_dump
         COMMAND sh -c "$0 lidar-sim --address 127.0.0.6 --discovery-port 45123 --seconds 6 >/dev/null 2>&1 & sleep 0.3; \
$0 lidar-dump --discovery-port 45123 --cmd-port 0 --data-port 0 --seconds 4; wait" $<TARGET_FILE:craneassist>)
# Under a sanitizer the simulated device sends at half its rate (its pacing is the wall
# clock's), so there the streaming is judged without the rate, and by the sanitizer.
set(lidar_rate_avia "2[45][0-9][0-9]")
set(lidar_rate_mid360 "2[01][0-9][0-9]")
set(lidar_fail "error")
if(NOT CRANEASSIST_SANITIZE STREQUAL "")
  set(lidar_rate_avia "[0-9]+")
  set(lidar_rate_mid360 "[0-9]+")
  set(lidar_fail "error|Sanitizer|runtime error:")
endif()
set_tests_properties(lidar.sim_and_dump PROPERTIES RUN_SERIAL TRUE TIMEOUT 60
  PASS_REGULAR_EXPRESSION "4 s: sampling 127\\.0\\.0\\.6 \\(0TFDG3U99101431\\) \\| ${lidar_rate_avia} packets/s, [0-9]+ points/s \\| lost 0, corrupt 0, unknown type 0, foreign 0, reordered 0"
  FAIL_REGULAR_EXPRESSION "${lidar_fail}")

# The same for the Mid-360 (the shipped crane's boom Mid-360, described though not fitted),
# over the Livox SDK 2 protocol: detected at its address, configured, streaming 200 000
# points/s in packets of 96.
add_test(NAME lidar.sim_and_dump_mid360
         COMMAND sh -c "$0 lidar-sim --mount boom_mid360 --address 127.0.0.7 --seconds 6 >/dev/null 2>&1 & sleep 0.3; \
$0 lidar-dump --model mid360 --detection-target 127.0.0.7 --discovery-port 0 --cmd-port 0 --data-port 0 --seconds 4; wait" $<TARGET_FILE:craneassist>)
set_tests_properties(lidar.sim_and_dump_mid360 PROPERTIES RUN_SERIAL TRUE TIMEOUT 60
  PASS_REGULAR_EXPRESSION "4 s: sampling 127\\.0\\.0\\.7 \\(47MDL9T0020193\\) \\| ${lidar_rate_mid360} packets/s, [0-9]+ points/s \\| lost 0, corrupt 0, unknown type 0, foreign 0, reordered 0"
  FAIL_REGULAR_EXPRESSION "${lidar_fail}")

# `craneassist serve` as a process: SIGTERM ends it cleanly, a broken config names the field,
# a control rate that is not the MPC's step is refused naming both,
# a CAN interface that cannot be opened names itself and the errno, `token add` writes a
# hash and nothing else.
foreach(mode sigterm bad_config control_period no_can config_check token_add tls scenario_record)
  add_test(NAME serve.process_${mode}
           COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/serve_process_test.sh ${mode} $<TARGET_FILE:craneassist>
                   ${CRANEASSIST_ROOT} ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(serve.process_${mode} PROPERTIES RUN_SERIAL TRUE TIMEOUT 120 SKIP_RETURN_CODE 77)
endforeach()

# The security suite (README.md, "Security model"): one test per attack of the hostile-
# network probe, through real sockets; attackers connect from their own 127.0.x.y.
add_executable(security_test ws_test_client.cpp security_connections_test.cpp security_traffic_test.cpp)
target_link_libraries(security_test PRIVATE craneassist_server GTest::gtest_main Boost::system Threads::Threads)
target_compile_definitions(security_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}"
                                                 CRANEASSIST_BINARY="$<TARGET_FILE:craneassist>")
add_dependencies(security_test craneassist)
gtest_discover_tests(security_test DISCOVERY_TIMEOUT 60 PROPERTIES RUN_SERIAL TRUE TIMEOUT 300 LABELS threaded ${CRANEASSIST_REALTIME_TEST_PROPERTIES})

# `bench soak --check` for 2 minutes (issue 17; the README's figures come from a 30-minute
# run): the service as a process under 100 viewers, an operator's commands, reconnect
# storms, slow readers, flooders and scanner probes; nothing the operator must receive is
# lost, no well-behaved viewer is closed, SIGTERM ends it with exit 0.
add_test(NAME bench.soak_check COMMAND ${CLI} bench soak --minutes 2 --check)
set_tests_properties(bench.soak_check PROPERTIES RUN_SERIAL TRUE TIMEOUT 400 LABELS bench
  PASS_REGULAR_EXPRESSION "every machine-independent target met")

# The live Foxglove view read by Foxglove's own client (@foxglove/ws-protocol) and checked
# against @foxglove/schemas: every channel, the token, read-only, the cap, a slow client.
# Skipped (77) where Node.js or tests/foxglove/node_modules is missing (deploy/test.sh runs
# `npm ci` there).
add_test(NAME foxglove.client_reads_every_channel
         COMMAND sh -c "command -v node >/dev/null && test -d node_modules/@foxglove/ws-protocol || { echo 'node or tests/foxglove/node_modules missing (npm ci in tests/foxglove/): skipped'; exit 77; }; node foxglove_client_test.mjs --bin \"$0\" $1"
                 $<TARGET_FILE:craneassist> "$<$<BOOL:${CRANEASSIST_SANITIZE}>:--sanitized>"
         WORKING_DIRECTORY ${CRANEASSIST_ROOT}/tests/foxglove)
set_tests_properties(foxglove.client_reads_every_channel PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900 LABELS threaded
  FAIL_REGULAR_EXPRESSION "Sanitizer|runtime error:")
