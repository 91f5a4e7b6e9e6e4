add_library(crane_model
  parameters.cpp
  kinematics.cpp
  dynamics.cpp
  actuator.cpp
  collision_spheres.cpp
  inverse_kinematics.cpp
  discrete_dynamics.cpp
)
target_include_directories(crane_model PUBLIC ${CRANEASSIST_ROOT})
target_link_libraries(crane_model PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json)

add_executable(crane_model_test
  test/kinematics_test.cpp
  test/json_reader_test.cpp
  test/dynamics_test.cpp
  test/hydraulics_test.cpp
  test/inverse_kinematics_test.cpp
  test/parameters_test.cpp
  test/discrete_dynamics_test.cpp
)
target_link_libraries(crane_model_test PRIVATE crane_model GTest::gtest_main)
target_compile_definitions(crane_model_test PRIVATE CRANEASSIST_SOURCE_DIR="${CRANEASSIST_ROOT}")
gtest_discover_tests(crane_model_test DISCOVERY_TIMEOUT 60)
