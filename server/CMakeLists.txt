add_library(craneassist_bench bench/bench_model.cpp bench/bench_edf.cpp bench/bench_plan.cpp bench/bench_mpc.cpp
            bench/targets.cpp)
target_link_libraries(craneassist_bench PUBLIC crane_model perception planning planning_ompl mpc crane_sim)
target_include_directories(craneassist_bench PRIVATE ${DYNAMICEDT3D_INCLUDE_DIRS} ${OCTOMAP_INCLUDE_DIRS})
target_link_libraries(craneassist_bench PRIVATE ${DYNAMICEDT3D_LIBRARIES} ${OCTOMAP_LIBRARIES})
add_library(craneassist_bench_server bench/bench_server.cpp bench/valve_peer.cpp bench/wake_probe.cpp bench/bench_lidar.cpp
            bench/bench_lidar_pipeline.cpp bench/bench_soak.cpp bench/soak_client.cpp bench/bench_certificate.cpp
            bench/bench_fleet.cpp)
target_link_libraries(craneassist_bench_server PUBLIC craneassist_server craneassist_lidar_io craneassist_machine
                      craneassist_fleet_local)

# The threads' runtime: the log, SCHED_FIFO, the I/O thread of its own (for the CAN and the
# LiDAR sockets). Below the service and the LiDAR driver both.
add_library(craneassist_runtime log.cpp realtime.cpp io_thread.cpp)
target_include_directories(craneassist_runtime PUBLIC ${CRANEASSIST_ROOT})
target_link_libraries(craneassist_runtime PUBLIC Boost::system Threads::Threads)

# The service: backends, workers, control loop, network. Beast is included only by the
# network's own files (net/ws_session, net/http_session, net/hub; compile time), Asio
# besides by ws_server.cpp, io_thread.cpp and crane_backend.cpp (the CAN socket on its own I/O thread).
add_library(craneassist_server
  server_config.cpp tokens.cpp blackbox.cpp blackbox_command.cpp configuration.cpp paths.cpp sim_backend.cpp crane_backend.cpp planner_worker.cpp perception_worker.cpp
  control_loop.cpp net/static_files.cpp net/admission.cpp net/ws_session.cpp net/http_session.cpp net/hub.cpp net/hub_fanout.cpp net/hub_simulation.cpp net/hub_history.cpp net/hub_stats.cpp net/history_reader.cpp net/command_gate.cpp net/foxglove_session.cpp net/foxglove_hub.cpp
  lidar_scans.cpp replay_scans.cpp ws_server.cpp service.cpp recording.cpp foxglove_messages.cpp foxglove_live.cpp field_slice.cpp cycle_messages.cpp scenario_recording.cpp
  fleet_telemetry.cpp)
target_link_libraries(craneassist_server PUBLIC craneassist_fleet craneassist_runtime craneassist_lidar_io protocol record assist crane_sim perception planning mpc craneassist_can Boost::system Threads::Threads)
# OpenSSL: TLS on the listener (net/flex_stream.hpp, ws_server.cpp) and the tokens' hashes.
target_link_libraries(craneassist_server PUBLIC OpenSSL::SSL OpenSSL::Crypto SQLite::SQLite3)
target_compile_definitions(craneassist_server PRIVATE CRANEASSIST_VERSION="${PROJECT_VERSION}"
                                                      CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")

add_executable(craneassist main.cpp cli_input.cpp token_command.cpp edf_command.cpp plan_command.cpp coverage_command.cpp lidar_commands.cpp
                           machine_sim_command.cpp)
target_compile_definitions(craneassist PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
target_link_libraries(craneassist PRIVATE craneassist_server craneassist_can craneassist_lidar_io craneassist_machine crane_sim perception planning craneassist_bench craneassist_bench_server CLI11::CLI11)
install(TARGETS craneassist RUNTIME DESTINATION bin)

add_executable(server_test test/server_config_test.cpp test/blackbox_test.cpp test/crane_backend_test.cpp test/crane_backend_lidar_test.cpp test/io_thread_test.cpp test/net_test.cpp
                           test/planner_worker_test.cpp test/authority_gate_test.cpp test/bench_targets_test.cpp test/foxglove_messages_test.cpp test/fleet_telemetry_test.cpp)
target_link_libraries(server_test PRIVATE craneassist_server craneassist_bench craneassist_fleet_local GTest::gtest_main)
target_compile_definitions(server_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
gtest_discover_tests(server_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS threaded ${CRANEASSIST_REALTIME_TEST_PROPERTIES})
add_subdirectory(can)
add_subdirectory(lidar)
add_subdirectory(machine)
