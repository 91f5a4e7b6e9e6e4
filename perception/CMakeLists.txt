# Perception lands with its own issue; the scene geometry (true distances, ray casts) is
# here already because the simulator and the scenario runner measure clearance with it.
add_library(perception_scene scene.cpp)
target_include_directories(perception_scene PUBLIC ${CRANEASSIST_ROOT})
target_link_libraries(perception_scene PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json)

add_executable(perception_test test/scene_test.cpp)
target_link_libraries(perception_test PRIVATE perception_scene GTest::gtest_main)
gtest_discover_tests(perception_test DISCOVERY_TIMEOUT 60)
