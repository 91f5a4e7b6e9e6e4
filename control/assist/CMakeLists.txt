# control/assist: the navigator (one control cycle, free of threads and clocks) and its
# supervisor.
add_library(assist joint_check.cpp navigator.cpp navigator_joystick.cpp joystick.cpp stop_code.cpp supervisor.cpp)
target_link_libraries(assist PUBLIC mpc crane_model planning)

add_executable(assist_test test/joint_check_test.cpp test/navigator_test.cpp test/joystick_test.cpp test/stop_code_test.cpp test/supervisor_test.cpp)
target_link_libraries(assist_test PRIVATE assist perception_field GTest::gtest_main)
target_compile_definitions(assist_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
gtest_discover_tests(assist_test DISCOVERY_TIMEOUT 60)
