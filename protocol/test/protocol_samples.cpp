// protocol_samples DIR: writes the sample messages for the ajv cross-check (check.mjs).
//   DIR/<type>_<n>.json          the output of every server builder and valid client frames
//   DIR/invalid/<type>_<n>.json  frames their schema refuses
// Each sample is first checked with this library's validator; a disagreement there fails
// here (exit 1), so ajv compares against what the C++ side verified.
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>

#include <nlohmann/json.hpp>

#include "protocol/messages.hpp"
#include "protocol/test/examples.hpp"

namespace fs = std::filesystem;
using craneassist::protocol::examples::Sample;

namespace {

bool writeAll(const std::vector<Sample>& samples, const fs::path& dir, bool must_conform) {
  fs::create_directories(dir);
  std::map<std::string, int> counts;
  bool ok = true;
  for (const Sample& sample : samples) {
    const fs::path file = dir / (sample.type + "_" + std::to_string(++counts[sample.type]) + ".json");
    const std::string problem = craneassist::protocol::validate(nlohmann::json::parse(sample.text), sample.type);
    if (must_conform && !problem.empty()) {
      std::cerr << "protocol_samples: " << file.filename().string() << " is refused: " << problem << "\n";
      ok = false;
    } else if (!must_conform && problem.empty()) {
      std::cerr << "protocol_samples: invalid/" << file.filename().string() << " conforms: " << sample.text << "\n";
      ok = false;
    }
    std::ofstream(file) << sample.text << "\n";
  }
  return ok;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: protocol_samples DIR\n";
    return 2;
  }
  try {
    namespace examples = craneassist::protocol::examples;
    const fs::path dir = argv[1];
    std::vector<Sample> valid = examples::serverSamples();
    for (auto& sample : examples::clientSamples()) valid.push_back(std::move(sample));
    const bool ok = writeAll(valid, dir, true) & writeAll(examples::invalidSamples(), dir / "invalid", false);
    std::cout << "protocol_samples: wrote " << valid.size() << " valid and " << examples::invalidSamples().size()
              << " invalid samples to " << dir.string() << "\n";
    return ok ? 0 : 1;
  } catch (const std::exception& e) {
    std::cerr << "protocol_samples: " << e.what() << "\n";
    return 1;
  }
}
