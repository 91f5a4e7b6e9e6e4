// `scenario --record FILE.mcap`: a scenario run recorded on the service's channels
// (recording.hpp), so that a run of the simulator and a run of the service open alike in
// Foxglove. Per control period: /joint_states, /status and /horizon as the service builds
// them (cycle_messages.hpp), /events for state and stop-reason changes, /reference for
// each new plan, /lidar/points and /edf_slice at the recording's rates; /commands holds the
// scenario's goal (when it is given) and each entry of its operator timeline as it is
// reached, session "scenario". Log times: the run's start (UTC) plus simulated time.
#pragma once

#include <functional>

#include "control/crane/parameters.hpp"
#include "control/sim/scenario_file.hpp"
#include "control/sim/scenario_runner.hpp"
#include "server/recording.hpp"

namespace craneassist::server {

// The observer for RunOptions::on_period; `recording`, `model` and `scenario` must outlive it.
std::function<void(const sim::PeriodView&)> scenarioRecorder(Recording& recording, const crane::CraneModel& model,
                                                            const sim::Scenario& scenario, double start_utc);

}  // namespace craneassist::server
