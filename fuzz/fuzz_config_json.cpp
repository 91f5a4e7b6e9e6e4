// libFuzzer target: the JSON files an integrator writes. The first byte picks the file
// kind (crane, perception, MPC, navigator, server, CAN frame map, scenario, scene,
// joystick script), the rest is its text. Every input must end in a value or in the
// loader's own error (which names the field); any other exception, a crash or a sanitizer
// report is a finding.
#include <cstddef>
#include <cstdint>
#include <fstream>
#include <string>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include "control/assist/navigator.hpp"
#include "control/crane/parameters.hpp"
#include "control/mpc/mpc_config.hpp"
#include "control/sim/scenario_file.hpp"
#include "perception/perception_config.hpp"
#include "perception/scene.hpp"
#include "server/can/frame_map.hpp"
#include "server/can/joystick_player.hpp"
#include "server/server_config.hpp"

namespace {
using nlohmann::json;
namespace ca = craneassist;

// The scenario loader reads its own text (it refuses duplicate keys while parsing): give it
// a file, one per fuzzing process.
std::string scenarioFile() {
  static const std::string path = "/tmp/craneassist_fuzz_scenario_" + std::to_string(::getpid()) + ".json";
  return path;
}

void parseKind(std::uint8_t kind, const std::string& text) {
  if (kind % 9 == 6) {
    {
      std::ofstream out(scenarioFile(), std::ios::binary | std::ios::trunc);
      out << text;
    }
    (void)ca::sim::loadScenarioFile(scenarioFile());
    return;
  }
  const json j = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return;  // the loaders turn a parse error into their own error
  switch (kind % 9) {
    case 0: (void)ca::crane::parseCraneModel(j); break;
    case 1: (void)ca::perception::parsePerceptionConfig(j); break;
    case 2: (void)ca::mpc::parseMpcConfig(j); break;
    case 3: (void)ca::assist::parseNavigatorConfig(j); break;
    case 4: (void)ca::server::parseServerConfig(j, "/nonexistent"); break;
    case 5: (void)ca::can::parseFrameMap(j); break;
    case 7: (void)ca::perception::parseScene(j); break;
    case 8: (void)ca::can::parseJoystickScript(j); break;
  }
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const std::string text(reinterpret_cast<const char*>(data) + 1, size - 1);
  try {
    parseKind(data[0], text);
  } catch (const ca::crane::ConfigError&) {
  } catch (const ca::sim::ScenarioError&) {
  } catch (const ca::perception::SceneError&) {
  }
  return 0;
}
