# The LiDARs' network side. craneassist_lidar: the Livox SDK 1 codec (standard library
# only). craneassist_lidar_io: the driver and the simulated device on Boost.Asio UDP.
add_library(craneassist_lidar livox_protocol.cpp livox_packets.cpp livox2_protocol.cpp)
target_include_directories(craneassist_lidar PUBLIC ${CRANEASSIST_ROOT})

add_library(craneassist_lidar_io livox_driver.cpp livox2_driver.cpp frame_assembler.cpp livox_device_sim.cpp livox2_device_sim.cpp simulated_firings.cpp deskew.cpp)
target_link_libraries(craneassist_lidar_io PUBLIC craneassist_lidar craneassist_runtime perception Eigen3::Eigen)

add_executable(lidar_test test/livox_protocol_test.cpp test/livox_loopback_test.cpp test/deskew_test.cpp test/livox2_test.cpp)
target_link_libraries(lidar_test PRIVATE craneassist_lidar_io GTest::gtest_main)
target_compile_definitions(lidar_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
gtest_discover_tests(lidar_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS threaded ${CRANEASSIST_REALTIME_TEST_PROPERTIES})
