# perception: scene geometry, point clouds, the simulated LiDAR, self-filter, OctoMap,
# the incremental distance field and its snapshots. PCL and OctoMap stay inside the .cpp
# files (compile time); the headers expose Eigen and plain types only.
add_library(perception_scene scene.cpp)

target_include_directories(perception_scene PUBLIC ${CRANEASSIST_ROOT})
target_link_libraries(perception_scene PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json)

add_library(perception_field voxel_grid.cpp distance_field.cpp distance_field_snapshot.cpp exact_edt.cpp scene_raster.cpp)
target_include_directories(perception_field PUBLIC ${CRANEASSIST_ROOT})
target_link_libraries(perception_field PUBLIC Eigen3::Eigen perception_scene)

add_library(perception
  perception_config.cpp
  point_cloud_io.cpp
  simulated_lidar.cpp
  self_filter.cpp
  occupancy_map.cpp
  perception_pipeline.cpp
)
target_link_libraries(perception PUBLIC perception_field perception_scene crane_model)
target_include_directories(perception PRIVATE ${OCTOMAP_INCLUDE_DIRS})
target_link_libraries(perception PRIVATE PkgConfig::PCL ${OCTOMAP_LIBRARIES})

add_executable(perception_test
  test/scene_test.cpp
  test/distance_field_test.cpp
  test/exact_edt_test.cpp
  test/point_cloud_io_test.cpp
  test/simulated_lidar_test.cpp
  test/pipeline_test.cpp
)
target_link_libraries(perception_test PRIVATE perception GTest::gtest_main)
target_compile_definitions(perception_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
gtest_discover_tests(perception_test DISCOVERY_TIMEOUT 120)
