# planning: reference splines, CMA-ES, PFRC-VP-STO, and the OMPL baseline it is measured
# against. OMPL's headers stay in ompl_baseline.cpp. The reference spline is a library of
# its own (Eigen and JSON only), so that control/mpc takes the spline without the planner.
add_library(planning_spline cubic_spline.cpp)
target_link_libraries(planning_spline PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json)
target_include_directories(planning_spline PUBLIC ${CRANEASSIST_ROOT})

add_library(planning via_point_spline.cpp cmaes.cpp vpsto_planner.cpp)
target_link_libraries(planning PUBLIC planning_spline crane_model perception_field perception_scene nlohmann_json::nlohmann_json)

add_library(planning_ompl ompl_baseline.cpp)
target_link_libraries(planning_ompl PUBLIC planning)
target_include_directories(planning_ompl PRIVATE ${OMPL_INCLUDE_DIRS})
target_link_libraries(planning_ompl PRIVATE ${OMPL_LIBRARIES})

add_executable(planning_test
  test/cubic_spline_test.cpp
  test/via_point_spline_test.cpp
  test/cmaes_test.cpp
  test/planner_test.cpp
)
target_link_libraries(planning_test PRIVATE planning planning_ompl GTest::gtest_main)
target_compile_definitions(planning_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
gtest_discover_tests(planning_test DISCOVERY_TIMEOUT 120)
