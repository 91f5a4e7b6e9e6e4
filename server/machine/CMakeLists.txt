# The machine behind the crane backend's CAN bus and LiDAR network, simulated: the plant,
# its valve controller and joint sensors on CAN frames, its Livox devices on UDP.
add_library(craneassist_machine crane_machine.cpp)
target_link_libraries(craneassist_machine PUBLIC crane_sim craneassist_can craneassist_lidar_io craneassist_runtime perception)

add_executable(machine_test test/crane_machine_test.cpp)
target_link_libraries(machine_test PRIVATE craneassist_machine GTest::gtest_main)
target_compile_definitions(machine_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
gtest_discover_tests(machine_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS threaded ${CRANEASSIST_REALTIME_TEST_PROPERTIES})
