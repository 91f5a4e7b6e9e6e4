# The machine behind the crane backend's CAN bus and LiDAR network, simulated: the plant,
# its valve controller and joint sensors on CAN frames, its Livox devices on UDP.
add_library(craneassist_machine crane_machine.cpp)
target_link_libraries(craneassist_machine PUBLIC crane_sim craneassist_can craneassist_lidar_io craneassist_runtime perception)
