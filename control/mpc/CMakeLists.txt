# control/mpc: the OCP, its Ipopt TNLP, warm start and time budget. Ipopt's headers and
# flags (pkg-config) stay private to this library.
add_library(mpc mpc_config.cpp ocp.cpp mpc_controller.cpp)
target_link_libraries(mpc PUBLIC crane_model planning_spline perception_field)
target_link_libraries(mpc PRIVATE PkgConfig::IPOPT)

add_executable(mpc_test test/ocp_test.cpp test/mpc_controller_test.cpp)
target_link_libraries(mpc_test PRIVATE mpc perception_scene GTest::gtest_main)
target_compile_definitions(mpc_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
gtest_discover_tests(mpc_test DISCOVERY_TIMEOUT 60)
