add_library(crane_sim faults.cpp plant.cpp scenario_file.cpp scenario_runner.cpp svg_plot.cpp)
target_link_libraries(crane_sim PUBLIC crane_model perception_scene perception planning assist)

add_executable(crane_sim_test test/plant_test.cpp test/scenario_file_test.cpp test/scenario_runner_test.cpp)
target_link_libraries(crane_sim_test PRIVATE crane_sim GTest::gtest_main)
target_compile_definitions(crane_sim_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
gtest_discover_tests(crane_sim_test DISCOVERY_TIMEOUT 60)
