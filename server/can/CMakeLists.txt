# SocketCAN I/O: frame map, codecs, socket, link pump, and the integrator tools behind
# `craneassist can-dump` / `can-sim`. Linux headers and nlohmann-json only (crane_model for
# the validated config reader).
add_library(craneassist_can frame_map.cpp codec.cpp can_socket.cpp can_link.cpp
                            frame_format.cpp joystick_player.cpp can_tools.cpp)
target_link_libraries(craneassist_can PUBLIC crane_model nlohmann_json::nlohmann_json)

add_executable(can_test test/can_test.cpp test/can_link_test.cpp test/joystick_encoder_test.cpp test/frame_format_test.cpp
                        test/joystick_player_test.cpp test/can_tools_test.cpp)
target_link_libraries(can_test PRIVATE craneassist_can GTest::gtest_main Threads::Threads)
target_compile_definitions(can_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
gtest_discover_tests(can_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS threaded ${CRANEASSIST_REALTIME_TEST_PROPERTIES})
