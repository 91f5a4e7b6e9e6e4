#include "server/cli_input.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "control/crane/json_reader.hpp"

namespace craneassist::server {

std::vector<double> parseNumbers(const std::string& text, std::size_t expected, const std::string& what) {
  std::istringstream in(text);
  std::vector<double> out;
  std::string word;
  while (in >> word) {
    std::size_t used = 0;
    double v = 0;
    try {
      v = std::stod(word, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != word.size() || !std::isfinite(v)) throw std::invalid_argument(what + ": '" + word + "' is not a number");
    out.push_back(v);
  }
  if (out.size() != expected) {
    throw std::invalid_argument(what + ": expected " + std::to_string(expected) + " numbers, got " +
                                std::to_string(out.size()));
  }
  return out;
}

perception::Scene loadSceneFile(const std::string& path) {
  const nlohmann::json j = config::readJsonFile(path, "scene");
  try {
    return perception::parseScene(j);
  } catch (const perception::SceneError& e) {
    throw std::invalid_argument(path + ": " + e.what());
  }
}

}  // namespace craneassist::server
